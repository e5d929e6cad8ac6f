#!/usr/bin/env node
// `npm start`: builds the WebAssembly decoder, the <crb-player> package (web-viewer/dist) and the crb CLI, encodes the demo scene into
// web-viewer/data/demo.crb, serves the viewer on localhost and prints its URL.
// Options: --port N (default $PORT or 8080; the next free port if taken), --host H,
// --skip-build (serve what is there).
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { startServer } from './server.mjs';

const here = path.dirname( fileURLToPath( import.meta.url ) );
const root = path.resolve( here, '..' );
const args = process.argv.slice( 2 );
const opt = ( name, def ) => ( args.includes( name ) ? args[ args.indexOf( name ) + 1 ] : def );
const run = ( cmd, argv ) => execFileSync( cmd, argv, { cwd: root, stdio: 'inherit' } );

if ( ! fs.existsSync( path.join( root, 'node_modules', 'three' ) ) ) {

	console.error( 'start: run `npm install` first (three.js, the test tools, binaryen)' );
	process.exit( 1 );

}

const dataDir = path.join( here, 'data' );
if ( ! args.includes( '--skip-build' ) ) {

	run( 'bash', [ path.join( here, 'build-wasm.sh' ) ] );
	run( process.execPath, [ path.join( here, 'build-js.mjs' ) ] );
	run( 'cargo', [ 'build', '--release', '--locked', '--quiet', '-p', 'crb-cli', '--bin', 'crb' ] );
	fs.mkdirSync( dataDir, { recursive: true } );
	run( path.join( root, 'target', 'release', 'crb' ), [ 'demo', '-o', path.join( dataDir, 'demo.crb' ), '--eps', '0.01' ] );

}

const host = opt( '--host', '127.0.0.1' );
let port = Number( opt( '--port', process.env.PORT || 8080 ) );
for ( let tries = 0; ; tries ++ ) {

	try {

		const { url } = await startServer( { port, host, dataDir } );
		console.log( `\ncrb viewer: ${url}  (demo: ${url}?file=data/demo.crb; any .crb in ${path.relative( root, dataDir )}/ as ?file=data/NAME.crb)` );
		break;

	} catch ( e ) {

		if ( e.code !== 'EADDRINUSE' || tries >= 20 ) throw e;
		port ++;

	}

}
