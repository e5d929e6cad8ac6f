#!/usr/bin/env node
// The phone benchmark of BENCHMARKS.md: the viewer page playing one file in headless Chromium
// as a Pixel 7 at pixel ratio 1 (paint is software here and would take the cores the decoder
// needs) with the CPU throttled (Emulation.setCPUThrottlingRate, 4× by default), served on
// localhost. Per run (a fresh browser each):
//   - first frame: navigation to the first decoded frame handed to the renderer (the
//     'crb-first-frame-decoded' mark), and to the first frame drawn;
//   - playback, judged by the decoder, not by paint: the speed of the worker's decoding ahead
//     (frames decoded ahead over the time it took: what the decoder sustains, whatever paint
//     leaves of the play rate), the frames shown per second of playback (paint-bound here),
//     the frames the worker decoded on request because they were not decoded ahead (decodeMs
//     over --slow-ms, default 25), and the worst;
//   - the window: its length, and the most frames held at once (decoded on demand);
//   - seeks: the time from seek() to the frame being shown, for a few frames both ways;
//   - memory: the peak RSS of the largest renderer process (the page and its workers), sampled every 100 ms
//     from /proc (a worker's WebAssembly memory is in no web API's count).
// Usage: node tests/web/phone.mjs --data DIR --file NAME.crb [--runs N] [--seconds S]
//                                 [--throttle K] [--frame-memory MiB] [--slow-ms MS]
// Prints a line per run and the medians, and the runs as JSON.
import fs from 'node:fs';
import { chromium, devices } from 'playwright-core';
import { launchOptions } from './chromium.mjs';
import { startServer } from '../../web-viewer/server.mjs';

const args = process.argv.slice( 2 );
const opt = ( name, def ) => ( args.includes( name ) ? args[ args.indexOf( name ) + 1 ] : def );
const dataDir = opt( '--data', null );
const file = opt( '--file', null );
if ( ! dataDir || ! file ) throw new Error( 'usage: phone.mjs --data DIR --file NAME.crb [--runs N] [--seconds S] [--throttle K] [--frame-memory MiB]' );
const runs = Number( opt( '--runs', 3 ) );
const seconds = Number( opt( '--seconds', 20 ) );
const throttle = Number( opt( '--throttle', 4 ) );
const frameMemory = opt( '--frame-memory', null );
const slowMs = Number( opt( '--slow-ms', 25 ) );
const median = ( values ) => [ ...values ].sort( ( a, b ) => a - b )[ values.length >> 1 ];

/** Resident set of the largest renderer process now (the page's, with its workers), kB. */
function rendererRssKb() {

	let largest = 0;
	for ( const pid of fs.readdirSync( '/proc' ).filter( ( d ) => /^\d+$/.test( d ) ) ) {

		try {

			const cmd = fs.readFileSync( `/proc/${pid}/cmdline`, 'latin1' );
			if ( ! cmd.includes( '--type=renderer' ) ) continue;
			const rss = /VmRSS:\s+(\d+)/.exec( fs.readFileSync( `/proc/${pid}/status`, 'latin1' ) );
			if ( rss ) largest = Math.max( largest, Number( rss[ 1 ] ) );

		} catch {

			// The process ended meanwhile.

		}

	}

	return largest;

}

async function run( url ) {

	const browser = await chromium.launch( launchOptions );
	const { viewport, userAgent, isMobile, hasTouch } = devices[ 'Pixel 7' ];
	const context = await browser.newContext( { viewport, userAgent, isMobile, hasTouch, deviceScaleFactor: 1 } );
	const page = await context.newPage();
	page.on( 'crash', () => console.error( 'the page crashed' ) );
	browser.on( 'disconnected', () => console.error( 'the browser went away' ) );
	page.on( 'console', ( m ) => { if ( m.type() === 'error' ) console.error( 'console: ' + m.text() ); } );
	page.on( 'pageerror', ( e ) => console.error( 'page error: ' + e.message ) );
	const cdp = await context.newCDPSession( page );
	await cdp.send( 'Emulation.setCPUThrottlingRate', { rate: throttle } );
	let peakKb = 0;
	const sampler = setInterval( () => { peakKb = Math.max( peakKb, rendererRssKb() ); }, 100 );
	// Frame messages as the viewer gets them: which frame, how long its decode took.
	await page.addInitScript( () => {

		window.__frames = [];

	} );
	const query = `file=${encodeURIComponent( 'data/' + file )}${frameMemory === null ? '' : `&frameMemory=${frameMemory}`}`;
	await page.goto( `${url}?${query}` );
	await page.waitForFunction( () => window.__crbViewer && window.__crbViewer.shownFrame >= 0, null, { timeout: 120_000 } );
	const first = await page.evaluate( () => {

		const mark = ( name ) => performance.getEntriesByName( name )[ 0 ]?.startTime ?? null;
		// Every frame message from now on.
		const v = window.__crbViewer, apply = v._onFrameMessage.bind( v );
		v._onFrameMessage = ( frame, generation ) => {

			window.__frames.push( { frame: frame.frame, decodeMs: frame.decodeMs, at: performance.now() } );
			apply( frame, generation );

		};

		return { decoded: mark( 'crb-first-frame-decoded' ), drawn: v.firstFrameMs };

	} );
	await page.waitForTimeout( seconds * 1000 );
	const play = await page.evaluate( () => {

		const f = window.__frames, s = window.__crbViewer.state();
		const span = f.length > 1 ? ( f.at( - 1 ).at - f[ 0 ].at ) / 1000 : 0;
		const l = window.__crbViewer.loader;
		return { shown: f.length, span, decodeMs: f.map( ( x ) => x.decodeMs ), frames: s.frames, framesReady: s.framesReady, windowFrames: s.windowFrames, heldMax: s.heldMax, aheadFrames: l.aheadFrames, aheadMs: l.aheadMs };

	} );
	// Seeks, once the whole file is in: paused, then frames both ways, each from seek() to shown.
	await page.waitForFunction( () => window.__crbViewer.complete, null, { timeout: 300_000 } );
	const seeks = await page.evaluate( async () => {

		const v = window.__crbViewer, n = v.header.frames;
		v.setPlaying( false );
		const out = [];
		for ( const f of [ Math.floor( n * 0.9 ), Math.floor( n * 0.1 ), Math.floor( n * 0.6 ), Math.floor( n * 0.3 ), n - 1, 1 ] ) {

			const t = performance.now();
			const shown = v.whenFrameShown( f );
			v.seek( f );
			await shown;
			out.push( { frame: f, ms: performance.now() - t } );

		}

		return out;

	} );
	clearInterval( sampler );
	await browser.close();
	const slow = play.decodeMs.filter( ( ms ) => ms > slowMs );
	return {
		firstDecodedMs: first.decoded, firstDrawnMs: first.drawn,
		shownPerSecond: play.span > 0 ? ( play.shown - 1 ) / play.span : 0, shown: play.shown,
		aheadPerSecond: play.aheadMs > 0 ? play.aheadFrames / play.aheadMs * 1000 : null, aheadFrames: play.aheadFrames,
		slowDecodes: slow.length, worstDecodeMs: Math.max( 0, ...play.decodeMs ),
		frames: play.frames, framesReady: play.framesReady, windowFrames: play.windowFrames, heldMax: play.heldMax,
		seeks, worstSeekMs: Math.max( ...seeks.map( ( s ) => s.ms ) ), peakRssMb: peakKb / 1024,
	};

}

const { server, url } = await startServer( { port: 0, dataDir } );
const results = [];
try {

	for ( let i = 0; i < runs; i ++ ) {

		const r = await run( url );
		results.push( r );
		console.log( `run ${i + 1}: first frame decoded ${r.firstDecodedMs.toFixed( 0 )} ms (drawn ${r.firstDrawnMs?.toFixed( 0 )} ms); ` +
			`decoding ahead at ${r.aheadPerSecond?.toFixed( 1 ) ?? '-'} frames/s (${r.aheadFrames} frames), ${r.shownPerSecond.toFixed( 1 )} frames shown/s, ${r.slowDecodes} of ${r.shown} decoded on request (worst ${r.worstDecodeMs.toFixed( 0 )} ms); ` +
			`window ${r.windowFrames ?? 'none'}, held ≤ ${r.heldMax}; seeks ≤ ${r.worstSeekMs.toFixed( 0 )} ms; renderer RSS peak ${r.peakRssMb.toFixed( 0 )} MB` );

	}

} finally {

	server.close();

}

const m = ( key ) => median( results.map( ( r ) => r[ key ] ) );
console.log( `median of ${runs} (${file}, Pixel 7, CPU ÷${throttle}${frameMemory === null ? '' : `, frame-memory ${frameMemory} MiB`}): ` +
	`first frame decoded ${m( 'firstDecodedMs' ).toFixed( 0 )} ms, decoding ahead at ${m( 'aheadPerSecond' )?.toFixed( 1 ) ?? '-'} frames/s, ${m( 'shownPerSecond' ).toFixed( 1 )} frames shown/s, ` +
	`${m( 'slowDecodes' )} decoded on request, seeks ≤ ${m( 'worstSeekMs' ).toFixed( 0 )} ms, renderer RSS peak ${m( 'peakRssMb' ).toFixed( 0 )} MB` );
console.log( JSON.stringify( results ) );
