// The packaged player (web-viewer/dist, from `npm run build`) on its own: copied into an empty
// folder with a page and a .crb, served by a bare static server (no import map, no
// node_modules, nothing of this repository), it plays; a bundler resolves `import 'crb-player'`
// through its package.json `exports`.
import { test, expect } from '@playwright/test';
import fs from 'node:fs';
import http from 'node:http';
import os from 'node:os';
import path from 'node:path';
import * as esbuild from 'esbuild';
import { DEFAULT_DIR, ROOT } from './fixtures.mjs';
import { watchErrors } from './helpers.mjs';

const DIST = path.join( ROOT, 'web-viewer', 'dist' );

/** Serves `dir` (index.html for a folder) and nothing else; `.wasm` as `wasmType`. */
function bareServer( dir, wasmType ) {

	const types = { '.html': 'text/html', '.js': 'text/javascript', '.wasm': wasmType, '.crb': 'application/octet-stream' };
	const server = http.createServer( ( req, res ) => {

		let file = path.join( dir, path.normalize( decodeURIComponent( new URL( req.url, 'http://x' ).pathname ) ) );
		if ( fs.existsSync( file ) && fs.statSync( file ).isDirectory() ) file = path.join( file, 'index.html' );
		if ( ! file.startsWith( dir ) || ! fs.existsSync( file ) || ! fs.statSync( file ).isFile() ) return res.writeHead( 404 ).end();
		res.writeHead( 200, { 'content-type': types[ path.extname( file ) ] || 'application/octet-stream' } );
		fs.createReadStream( file ).pipe( res );

	} );
	return new Promise( ( resolve ) => server.listen( 0, '127.0.0.1', () => resolve( { server, url: `http://127.0.0.1:${server.address().port}/` } ) ) );

}

test( 'the package folder plays from a bare static server, with nothing else', async ( { page } ) => {

	const site = fs.mkdtempSync( path.join( os.tmpdir(), 'crb-site-' ) );
	fs.cpSync( DIST, path.join( site, 'crb-player' ), { recursive: true } );
	fs.copyFileSync( path.join( DEFAULT_DIR, 'demo.crb' ), path.join( site, 'scene.crb' ) );
	fs.writeFileSync( path.join( site, 'index.html' ), `<!DOCTYPE html>
<meta charset="utf-8">
<link rel="icon" href="data:,">
<script type="module" src="crb-player/crb-player.js"></script>
<crb-player src="scene.crb" autoplay loop controls style="width: 640px; height: 360px"></crb-player>
` );
	// As a server that knows .wasm would send it, then as one that does not (no streaming compile).
	for ( const wasmType of [ 'application/wasm', 'application/octet-stream' ] ) {

		const errors = watchErrors( page );
		const { server, url } = await bareServer( site, wasmType );
		const requests = [];
		page.on( 'response', ( r ) => requests.push( [ r.status(), r.url() ] ) );
		try {

			await page.goto( url );
			await page.waitForFunction( () => {

				const p = document.querySelector( 'crb-player' );
				return p.playing && p.currentFrame > 0;

			}, null, { timeout: 30_000 } );
			expect( await page.evaluate( () => document.querySelector( 'script[type=importmap]' ) ) ).toBeNull();
			expect( requests.filter( ( [ status ] ) => status >= 400 ), wasmType ).toEqual( [] );
			const names = requests.map( ( [ , u ] ) => new URL( u ).pathname ).sort();
			expect( names ).toContain( '/crb-player/decoder-worker.js' );
			expect( names ).toContain( '/crb-player/crb_decoder_bg.wasm' );
			expect( names.every( ( n ) => n === '/' || n === '/scene.crb' || n.startsWith( '/crb-player/' ) ) ).toBe( true );
			errors.check();

		} finally {

			page.removeAllListeners( 'response' );
			server.close();

		}

	}

	fs.rmSync( site, { recursive: true } );

} );

test( 'package.json: exports with types first; a bundler resolves `import \'crb-player\'`', async () => {

	const pkg = JSON.parse( fs.readFileSync( path.join( DIST, 'package.json' ), 'utf8' ) );
	expect( pkg.name ).toBe( 'crb-player' );
	expect( pkg.type ).toBe( 'module' );
	expect( Object.keys( pkg.exports[ '.' ] )[ 0 ] ).toBe( 'types' );
	for ( const f of [ pkg.exports[ '.' ].types, pkg.exports[ '.' ].default, './decoder-worker.js', './crb_decoder_bg.wasm' ] ) expect( fs.existsSync( path.join( DIST, f ) ), f ).toBe( true );
	expect( fs.readFileSync( path.join( DIST, pkg.exports[ '.' ].types ), 'utf8' ) ).toMatch( /interface HTMLElementTagNameMap[^}]*'crb-player': CrbPlayer/ );
	expect( pkg.dependencies ?? {}, 'three.js is bundled' ).toEqual( {} );

	const app = fs.mkdtempSync( path.join( os.tmpdir(), 'crb-app-' ) );
	fs.cpSync( DIST, path.join( app, 'node_modules', 'crb-player' ), { recursive: true } );
	fs.writeFileSync( path.join( app, 'main.js' ), `import { CrbPlayer } from 'crb-player';\nimport 'crb-player';\nconsole.log( CrbPlayer.maxContexts );\n` );
	const out = await esbuild.build( { entryPoints: [ path.join( app, 'main.js' ) ], bundle: true, format: 'esm', write: false, absWorkingDir: app, outdir: path.join( app, 'out' ), splitting: true, logLevel: 'silent' } );
	const code = out.outputFiles.map( ( f ) => f.text ).join( '\n' );
	expect( code ).toContain( 'crb-player' );
	expect( code ).toContain( 'decoder-worker.js' );
	fs.rmSync( app, { recursive: true } );

} );
