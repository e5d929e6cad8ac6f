#!/usr/bin/env node
// A tiny static server for the viewer (no framework): `node web-viewer/server.mjs [--port N]
// [--host H] [--data DIR]`. Serves
//   /               web-viewer/ (index.html, embed.html, main.js, src/, pkg/, dist/)
//   /vendor/three/  node_modules/three/ (the import map points here)
//   /data/          DIR (default web-viewer/data): the .crb files
// A data request may add ?throttle=N to arrive at about N KiB per 100 ms, in 16 KiB pieces, so
// tests can watch playback start while the file is still downloading.
// Exports startServer() for the tests; prints "crb viewer: http://…/" when run directly.
import http from 'node:http';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname( fileURLToPath( import.meta.url ) );
const root = path.resolve( here, '..' );

const TYPES = {
	'.html': 'text/html; charset=utf-8', '.js': 'text/javascript; charset=utf-8', '.mjs': 'text/javascript; charset=utf-8',
	'.css': 'text/css; charset=utf-8', '.json': 'application/json', '.wasm': 'application/wasm', '.map': 'application/json',
	'.ts': 'text/plain; charset=utf-8', '.png': 'image/png', '.svg': 'image/svg+xml', '.ico': 'image/x-icon',
	'.crb': 'application/octet-stream',
};

/** Resolves a URL path under a root directory, refusing anything that escapes it. */
function under( dir, rel ) {

	const p = path.resolve( dir, '.' + path.posix.normalize( '/' + rel ) );
	return p === dir || p.startsWith( dir + path.sep ) ? p : null;

}

function route( pathname, dataDir ) {

	if ( pathname.startsWith( '/vendor/three/' ) ) return under( path.join( root, 'node_modules', 'three' ), pathname.slice( '/vendor/three/'.length ) );
	if ( pathname.startsWith( '/data/' ) ) return under( dataDir, pathname.slice( '/data/'.length ) );
	return under( here, pathname === '/' ? 'index.html' : pathname.slice( 1 ) );

}

/**
 * Starts the server. Resolves with {server, url}.
 * @param {{port?: number, host?: string, dataDir?: string, quiet?: boolean}} options
 */
export function startServer( { port = 8080, host = '127.0.0.1', dataDir = path.join( here, 'data' ) } = {} ) {

	dataDir = path.resolve( dataDir );
	const server = http.createServer( ( req, res ) => {

		const url = new URL( req.url, 'http://localhost' );
		let file;
		try {

			file = route( decodeURIComponent( url.pathname ), dataDir );

		} catch {

			file = null;

		}

		if ( file === null || req.method !== 'GET' && req.method !== 'HEAD' ) {

			res.writeHead( 400 ).end( 'bad request' );
			return;

		}

		fs.stat( file, ( err, st ) => {

			if ( err || ! st.isFile() ) {

				res.writeHead( 404, { 'content-type': 'text/plain' } ).end( 'not found: ' + url.pathname );
				return;

			}

			res.writeHead( 200, {
				'content-type': TYPES[ path.extname( file ) ] || 'application/octet-stream',
				'content-length': st.size,
				'cache-control': 'no-cache',
			} );
			if ( req.method === 'HEAD' ) return res.end();
			const throttle = Number( url.searchParams.get( 'throttle' ) || 0 );
			if ( ! throttle ) {

				fs.createReadStream( file ).pipe( res );
				return;

			}

			// Slow delivery: 16 KiB pieces, `throttle` KiB per 100 ms.
			const data = fs.readFileSync( file );
			const piece = 16 * 1024;
			const delay = Math.max( 1, 100 * 16 / throttle );
			let at = 0;
			const next = () => {

				if ( res.destroyed ) return;
				res.write( data.subarray( at, at + piece ) );
				at += piece;
				if ( at < data.length ) setTimeout( next, delay );
				else res.end();

			};

			next();

		} );

	} );
	return new Promise( ( resolve, reject ) => {

		server.once( 'error', reject );
		server.listen( port, host, () => {

			const addr = server.address();
			resolve( { server, url: `http://${host}:${addr.port}/` } );

		} );

	} );

}

if ( process.argv[ 1 ] && path.resolve( process.argv[ 1 ] ) === fileURLToPath( import.meta.url ) ) {

	const args = process.argv.slice( 2 );
	const opt = ( name, def ) => {

		const i = args.indexOf( name );
		return i >= 0 ? args[ i + 1 ] : def;

	};

	const { url } = await startServer( { port: Number( opt( '--port', 8080 ) ), host: opt( '--host', '127.0.0.1' ), dataDir: opt( '--data', path.join( here, 'data' ) ) } );
	console.log( `crb viewer: ${url}` );

}
