#!/usr/bin/env node
// Bundles the viewer's main-thread code with three.js into web-viewer/src/viewer.bundle.js
// (minified, ES module; a build output, git-ignored). Unbundled, the page would fetch and
// parse 2.1 MB of three.js modules before the first frame; bundled and tree-shaken it is a
// fraction of that. crb-loader.js stays a module of its own: main.js imports it first to
// start the download at once, and the bundle must share that very CrbLoader class.
// The decoder worker is not bundled (three small modules, loaded in parallel).
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import * as esbuild from 'esbuild';

const here = path.dirname( fileURLToPath( import.meta.url ) );

const keepLoaderExternal = {
	name: 'crb-loader-external',
	setup( build ) {

		build.onResolve( { filter: /(^|\/)crb-loader\.js$/ }, () => ( { path: './crb-loader.js', external: true } ) );

	},
};

const result = await esbuild.build( {
	entryPoints: [ path.join( here, 'src', 'viewer-entry.js' ) ],
	outfile: path.join( here, 'src', 'viewer.bundle.js' ),
	bundle: true,
	minify: true,
	format: 'esm',
	target: 'es2022',
	sourcemap: true,
	legalComments: 'eof',
	plugins: [ keepLoaderExternal ],
	metafile: true,
	logLevel: 'warning',
} );
const out = Object.entries( result.metafile.outputs ).find( ( [ name ] ) => name.endsWith( '.js' ) );
console.log( `build-js: web-viewer/src/viewer.bundle.js: ${out[ 1 ].bytes} bytes` );
