#!/usr/bin/env node
// Builds the `<crb-player>` package into web-viewer/dist/ (a build output, git-ignored):
//   crb-player.js        the ES-module entry: defines the element (small: element, UI, loader)
//   crb-view.js          what the element import()s once it is in view: the renderer, three.js
//   (no shared chunk: the entry and the renderer side import no module in common, so the
//   renderer arrives in one request, preloadable by name)
//   decoder-worker.js    the decoder Worker with the wasm-bindgen glue, one file
//   crb_decoder_bg.wasm  the decoder (web-viewer/pkg, from build-wasm.sh; not rebuilt here)
//   crb-player.d.ts and the crb-decoder.d.ts it imports, package.json (`exports`, types first), README.md
// Everything is minified and found relative to crb-player.js (import.meta.url), so the folder
// works as it is from any static server, and from a bundler as the `crb-player` package.
// three.js is bundled, not a peer dependency: the player patches three's shader chunks by
// name (onBeforeCompile), which ties it to one three.js release, and a bare `import 'three'`
// would need an import map or a bundler on every page that embeds a player.
import fs from 'node:fs';
import path from 'node:path';
import zlib from 'node:zlib';
import { fileURLToPath } from 'node:url';
import * as esbuild from 'esbuild';

const here = path.dirname( fileURLToPath( import.meta.url ) );
const src = path.join( here, 'src' );
const dist = path.join( here, 'dist' );
const version = JSON.parse( fs.readFileSync( path.join( here, '..', 'package.json' ), 'utf8' ) ).version;

// In the package the worker and the .wasm sit next to the entry (see crb-assets.js).
const packagedAssets = {
	name: 'crb-packaged-assets',
	setup( build ) {

		build.onLoad( { filter: /crb-assets\.js$/ }, () => ( {
			contents: `export const CrbAssets = { workerUrl: new URL( './decoder-worker.js', import.meta.url ), wasmUrl: new URL( './crb_decoder_bg.wasm', import.meta.url ) };`,
			loader: 'js',
		} ) );

	},
};

const common = { bundle: true, minify: true, format: 'esm', target: 'es2022', legalComments: 'eof', logLevel: 'warning' };
fs.rmSync( dist, { recursive: true, force: true } );
await esbuild.build( {
	...common,
	entryPoints: { 'crb-player': path.join( src, 'crb-player.js' ), 'crb-view': path.join( src, 'viewer-entry.js' ) },
	outdir: dist,
	splitting: true,
	chunkNames: 'chunk-[hash]',
	plugins: [ packagedAssets ],
} );
await esbuild.build( { ...common, entryPoints: [ path.join( src, 'decoder-worker.js' ) ], outfile: path.join( dist, 'decoder-worker.js' ) } );
fs.copyFileSync( path.join( here, 'pkg', 'crb_decoder_bg.wasm' ), path.join( dist, 'crb_decoder_bg.wasm' ) );
// crb-player.d.ts takes the header's type from the decoder's declaration.
for ( const types of [ 'crb-player.d.ts', 'crb-decoder.d.ts' ] ) fs.copyFileSync( path.join( src, types ), path.join( dist, types ) );
fs.writeFileSync( path.join( dist, 'package.json' ), JSON.stringify( {
	name: 'crb-player',
	version,
	description: '<crb-player>: a web component that streams and plays .crb time-varying 3D data (three.js and the decoder bundled)',
	license: 'MIT',
	type: 'module',
	main: './crb-player.js',
	module: './crb-player.js',
	types: './crb-player.d.ts',
	exports: {
		'.': { types: './crb-player.d.ts', default: './crb-player.js' },
		'./decoder-worker.js': './decoder-worker.js',
		'./crb_decoder_bg.wasm': './crb_decoder_bg.wasm',
		'./package.json': './package.json',
	},
	sideEffects: [ './crb-player.js' ],
}, null, 2 ) + '\n' );
fs.writeFileSync( path.join( dist, 'README.md' ), `# crb-player ${version}

\`<crb-player>\` plays \`.crb\` files (time-varying 3D data) on any page. Serve this folder as it
is; nothing else is needed (three.js and the WebAssembly decoder are inside).

\`\`\`html
<script type="module" src="crb-player/crb-player.js"></script>
<crb-player src="scene.crb" autoplay loop controls></crb-player>
\`\`\`

From a bundler: \`import 'crb-player';\` (or \`import { CrbPlayer } from 'crb-player';\`). The
element finds \`decoder-worker.js\` and \`crb_decoder_bg.wasm\` next to \`crb-player.js\` through
\`new URL( …, import.meta.url )\`, which Vite, webpack 5, Parcel and Rollup's URL plugins copy
along. API and events: \`crb-player.d.ts\`.
` );

let raw = 0, gz = 0;
for ( const name of fs.readdirSync( dist ).sort() ) {

	if ( ! /\.(js|wasm)$/.test( name ) ) continue;
	const bytes = fs.readFileSync( path.join( dist, name ) );
	raw += bytes.length;
	gz += zlib.gzipSync( bytes, { level: 9 } ).length;

}

console.log( `build-js: web-viewer/dist: ${raw} bytes of .js and .wasm (${gz} gzipped)` );
