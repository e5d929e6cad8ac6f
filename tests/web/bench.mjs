#!/usr/bin/env node
// Browser benchmarks, headless Debian chromium: prints the figures as text and JSON.
//   1. WASM decode: node-frames per second reconstructing every frame with frameInto, single
//      threaded (web-viewer/bench.html), on a file given by --file (default: the bench fixture);
//      the parse of the whole file, and, streamed in, the decoding time of the tables and then
//      of the first block of frames once its bytes are in.
//   2. Time from navigation to the first rendered frame of the demo scene served on localhost
//      (median of --runs fresh page loads, default 9; performance.now() at the first render
//      that showed a decoded frame, which is measured from navigation start), with the median
//      of each step of the load (performance marks of the page and the worker).
//      --first-frame-file NAME.crb loads another file; --delay MS holds its response that long,
//      as a network would (the decoder's worker warms up meanwhile).
//   3. Frames per second on the viewer page (1280×720, devicePixelRatio 1), for the demo and a
//      200,000-node scene: while playing (draws per second, and distinct file frames shown per
//      second: at most the file's 30), and while the camera turns (a draw every animation frame).
//   4. The package's size: web-viewer/dist's .js and .wasm, gzipped (-9).
// Usage: node tests/web/bench.mjs [--data DIR] [--file NAME.crb] [--runs N] [--baseline DIR] [--decode-only]
//                                 [--first-frame-file NAME.crb] [--delay MS]
//   --decode-only: part 1 alone.
// Needs the fixtures (tests/web/fixtures.mjs makes them), web-viewer/pkg and web-viewer/dist.
import fs from 'node:fs';
import path from 'node:path';
import zlib from 'node:zlib';
import { chromium } from 'playwright-core';
import { launchOptions } from './chromium.mjs';
import { startServer } from '../../web-viewer/server.mjs';
import { ROOT, ensureFixtures, sections } from './fixtures.mjs';

const args = process.argv.slice( 2 );
const opt = ( name, def ) => ( args.includes( name ) ? args[ args.indexOf( name ) + 1 ] : def );
const dataDir = await ensureFixtures( { bench: true, dir: opt( '--data', undefined ) } );
const file = opt( '--file', 'bench.crb' );
const runs = Number( opt( '--runs', 9 ) );
const decodeOnly = args.includes( '--decode-only' );
const firstFrameFile = opt( '--first-frame-file', 'demo.crb' );
const delayMs = Number( opt( '--delay', 0 ) );
const median = ( values ) => [ ...values ].sort( ( a, b ) => a - b )[ values.length >> 1 ];

/** Part 1's lines. */
function printDecode( r, warmedUp ) {

	console.log( `WASM decode (${r.file}: ${r.nodes} nodes × ${r.frames} frames, ${r.rbCount} RBs, ${r.unCount} UNs, ${r.bytes} bytes)` );
	console.log( `  frameInto, all frames:      ${( r.nodeFramesPerSecond / 1e6 ).toFixed( 1 )} M node-frames/s (${r.msPerFrame.toFixed( 3 )} ms/frame, target ≥ 150 M)` );
	console.log( `  parse (whole file):         ${r.parseMs.toFixed( 1 )} ms (${r.parseMBps.toFixed( 1 )} MB/s)` );
	if ( r.firstBlock ) {

		const both = ( b ) => `${b.ms.toFixed( 1 )} ms (the tables before it ${b.tablesMs.toFixed( 1 )} ms)`;
		console.log( `  first block, streamed:      ${both( r.firstBlock )} in a fresh page: ${r.firstBlock.frames} frame${r.firstBlock.frames === 1 ? '' : 's'}, ${r.firstBlock.bytes} bytes, pushed in 16 KiB pieces once they are in; target ≤ 100 ms` );
		console.log( `    after CrbDecoder.warmUp:  ${both( warmedUp.firstBlock )} (warm-up ${warmedUp.warmUpMs.toFixed( 1 )} ms, 250 ms before the bytes); hot: ${both( r.firstBlockWarm )}` );

	}

	console.log( `  parse + every frame once:   ${( r.allFramesIncludingParseNodeFramesPerSecond / 1e6 ).toFixed( 1 )} M node-frames/s` );
	console.log( `  GPU-path data per frame:    ${r.gpuPathMsPerFrame.toFixed( 4 )} ms (RB transforms + UN positions)` );

}

/** web-viewer/bench.html's result for `file`, in a page of its own. */
async function decodeBench( browser, url, file, query = '' ) {

	const fram = sections( fs.readFileSync( path.join( dataDir, file ) ) ).find( ( s ) => s.tag === 'FRAM' );
	const page = await browser.newPage();
	await page.goto( `${url}bench.html?file=data/${file}${query}${fram ? `&firstBlock=${fram.start}-${fram.end}` : ''}` );
	await page.waitForFunction( () => window.__benchResult, null, { timeout: 120000 } );
	const r = await page.evaluate( () => window.__benchResult );
	await page.close();
	if ( r.error ) throw new Error( `${file}: ${r.error}` );
	return r;

}

/** Draws per second and distinct frames per second over `ms`, playing; then turning the camera. */
async function frameRates( browser, url, file, ms = 4000 ) {

	const context = await browser.newContext( { viewport: { width: 1280, height: 720 } } );
	const p = await context.newPage();
	await p.goto( `${url}?file=data/${file}` );
	await p.waitForFunction( () => window.__crbViewer && window.__crbViewer.state().complete && window.__crbViewer.shownFrame >= 0, null, { timeout: 120000 } );
	const rates = await p.evaluate( async ( ms ) => {

		const v = window.__crbViewer;
		const player = document.getElementById( 'player' );
		const render = v.renderer.render.bind( v.renderer );
		let draws = 0, frames = 0;
		v.renderer.render = ( ...a ) => { draws ++; return render( ...a ); };
		player.addEventListener( 'frame', () => frames ++ );
		const measure = async () => {

			draws = frames = 0;
			const t0 = performance.now();
			await new Promise( ( r ) => setTimeout( r, ms ) );
			const s = ( performance.now() - t0 ) / 1000;
			return { drawsPerSecond: draws / s, framesPerSecond: frames / s };

		};

		player.play();
		await new Promise( ( r ) => setTimeout( r, 500 ) );
		const playing = await measure();
		player.pause();
		v.controls.autoRotate = true;
		v.controls.autoRotateSpeed = 10;
		const orbiting = await measure();
		return { playing, orbitingDrawsPerSecond: orbiting.drawsPerSecond, nodes: v.header.nodes, path: v.state().path };

	}, ms );
	await context.close();
	return rates;

}

if ( ! fs.existsSync( path.join( ROOT, 'web-viewer', 'dist', 'crb-player.js' ) ) ) {

	console.error( 'bench: web-viewer/dist is missing: npm run build first' );
	process.exit( 2 );

}

const { server, url } = await startServer( { port: 0, dataDir } );
const browser = await chromium.launch( launchOptions );
try {

	const r = await decodeBench( browser, url, file );
	// A fresh page, so that its first block is decoded after a warm-up only.
	const warmedUp = await decodeBench( browser, url, file, '&warmUp=1&ms=200' );

	printDecode( r, warmedUp );
	if ( decodeOnly ) {

		console.log( JSON.stringify( { wasmDecode: r, wasmDecodeAfterWarmUp: warmedUp } ) );
		await browser.close();
		server.close();
		process.exit( 0 );

	}

	// With --baseline DIR (a checkout of an earlier commit, its web-viewer built), its viewer is
	// served too and the loads alternate between the two: on a shared machine only figures
	// taken side by side compare.
	const baseline = opt( '--baseline', null );
	const base = baseline ? await ( await import( path.resolve( baseline, 'web-viewer', 'server.mjs' ) ) ).startServer( { port: 0, dataDir } ) : null;
	const firstLoad = async ( at ) => {

		const context = await browser.newContext( { viewport: { width: 1280, height: 720 } } );
		const p = await context.newPage();
		if ( delayMs > 0 ) await p.route( `**/data/${firstFrameFile}`, async ( route ) => {

			await new Promise( ( resolve ) => setTimeout( resolve, delayMs ) );
			await route.continue();

		} );
		await p.goto( `${at}?file=data/${firstFrameFile}` );
		await p.waitForFunction( () => window.__crbViewer && window.__crbViewer.firstFrameMs !== null, null, { timeout: 60000 } );
		const r = await p.evaluate( () => {

			const v = window.__crbViewer;
			const at = Object.fromEntries( performance.getEntriesByType( 'mark' ).map( ( m ) => [ m.name.replace( /^crb-/, '' ), m.startTime ] ) );
			// The worker's steps, in ms since the epoch, onto the page's clock.
			for ( const [ k, t ] of Object.entries( v.loader.timing ?? {} ) ) at[ 'worker ' + k ] = t - performance.timeOrigin;
			at[ 'DOMContentLoaded' ] = performance.getEntriesByType( 'navigation' )[ 0 ].domContentLoadedEventStart;
			return { first: v.firstFrameMs, at };

		} );
		await context.close();
		return r;

	};

	const firstFrame = [];
	const baseFirstFrame = [];
	const steps = [];
	for ( let i = 0; i < runs; i ++ ) {

		if ( base && i % 2 ) baseFirstFrame.push( ( await firstLoad( base.url ) ).first );
		const r = await firstLoad( url );
		firstFrame.push( r.first );
		steps.push( r.at );
		if ( base && ! ( i % 2 ) ) baseFirstFrame.push( ( await firstLoad( base.url ) ).first );

	}

	base?.server.close();
	const stepMedians = Object.keys( steps[ 0 ] ).map( ( k ) => [ k, median( steps.map( ( s ) => s[ k ] ).filter( ( t ) => t !== undefined ) ) ] ).sort( ( a, b ) => a[ 1 ] - b[ 1 ] );
	const demoRates = await frameRates( browser, url, 'demo.crb' );
	const bigRates = await frameRates( browser, url, 'bench200k.crb' );
	const pkgDir = path.join( ROOT, 'web-viewer', 'dist' );
	const files = fs.readdirSync( pkgDir ).filter( ( f ) => /\.(js|wasm)$/.test( f ) ).sort().map( ( f ) => {

		const bytes = fs.readFileSync( path.join( pkgDir, f ) );
		return { file: f, bytes: bytes.length, gzip: zlib.gzipSync( bytes, { level: 9 } ).length };

	} );
	const pkg = { files, bytes: files.reduce( ( n, f ) => n + f.bytes, 0 ), gzip: files.reduce( ( n, f ) => n + f.gzip, 0 ) };
	const ffMedian = median( firstFrame );
	console.log( `First rendered frame, ${firstFrameFile} on localhost${delayMs ? `, its response held ${delayMs} ms` : ''}: median ${ffMedian.toFixed( 0 )} ms over ${runs} loads (${[ ...firstFrame ].sort( ( a, b ) => a - b ).map( ( v ) => v.toFixed( 0 ) ).join( ', ' )}; target < 500 ms)` );
	if ( base ) console.log( `  baseline (${baseline}), loads alternating with those: median ${median( baseFirstFrame ).toFixed( 0 )} ms (${[ ...baseFirstFrame ].sort( ( a, b ) => a - b ).map( ( v ) => v.toFixed( 0 ) ).join( ', ' )})` );
	console.log( '  median time of each step (ms from navigation):' );
	for ( const [ k, t ] of stepMedians ) console.log( `    ${k.padEnd( 26 )} ${t.toFixed( 0 )}` );
	for ( const [ name, fr ] of [ [ 'demo', demoRates ], [ '200k-node scene', bigRates ] ] ) {

		console.log( `Frames per second, ${name} (${fr.nodes} nodes, ${fr.path} path, 1280×720): playing ${fr.playing.drawsPerSecond.toFixed( 1 )} draws/s (${fr.playing.framesPerSecond.toFixed( 1 )} file frames/s), camera turning ${fr.orbitingDrawsPerSecond.toFixed( 1 )} draws/s` );

	}

	console.log( `Package (web-viewer/dist): ${pkg.bytes} bytes of .js and .wasm, ${pkg.gzip} gzipped (${files.map( ( f ) => `${f.file} ${f.gzip}` ).join( ', ' )})` );
	console.log( JSON.stringify( { wasmDecode: r, wasmDecodeAfterWarmUp: warmedUp, firstFrameMs: { median: ffMedian, runs: firstFrame, steps: Object.fromEntries( stepMedians ), baseline: base ? { dir: baseline, median: median( baseFirstFrame ), runs: baseFirstFrame } : null }, frameRates: { demo: demoRates, scene200k: bigRates }, package: pkg } ) );

} finally {

	await browser.close();
	server.close();

}
