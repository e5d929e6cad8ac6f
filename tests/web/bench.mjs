#!/usr/bin/env node
// Browser benchmarks, headless Debian chromium: prints the figures as text and JSON.
//   1. WASM decode: node-frames per second reconstructing every frame with frameInto, single
//      threaded (web-viewer/bench.html), on a file given by --file (default: the bench fixture).
//   2. Time from navigation to the first rendered frame of the demo scene served on localhost
//      (median of --runs fresh page loads; performance.now() at the first render that showed
//      a decoded frame, which is measured from navigation start).
// Usage: node tests/web/bench.mjs [--data DIR] [--file NAME.crb] [--runs N]
// Needs the fixtures (tests/web/fixtures.mjs makes them) and a built web-viewer/pkg.
import path from 'node:path';
import { chromium } from 'playwright-core';
import { launchOptions } from './chromium.mjs';
import { startServer } from '../../web-viewer/server.mjs';
import { ensureFixtures } from './fixtures.mjs';

const args = process.argv.slice( 2 );
const opt = ( name, def ) => ( args.includes( name ) ? args[ args.indexOf( name ) + 1 ] : def );
const dataDir = await ensureFixtures( { bench: true, dir: opt( '--data', undefined ) } );
const file = opt( '--file', 'bench.crb' );
const runs = Number( opt( '--runs', 5 ) );

const { server, url } = await startServer( { port: 0, dataDir } );
const browser = await chromium.launch( launchOptions );
try {

	const page = await browser.newPage();
	await page.goto( `${url}bench.html?file=data/${file}` );
	await page.waitForFunction( () => window.__benchResult, null, { timeout: 120000 } );
	const r = await page.evaluate( () => window.__benchResult );
	if ( r.error ) throw new Error( r.error );
	await page.close();

	const firstFrame = [];
	for ( let i = 0; i < runs; i ++ ) {

		const context = await browser.newContext( { viewport: { width: 1280, height: 720 } } );
		const p = await context.newPage();
		await p.goto( `${url}?file=data/demo.crb` );
		await p.waitForFunction( () => window.__crbViewer && window.__crbViewer.firstFrameMs !== null, null, { timeout: 30000 } );
		firstFrame.push( await p.evaluate( () => window.__crbViewer.firstFrameMs ) );
		await context.close();

	}

	firstFrame.sort( ( a, b ) => a - b );
	const median = firstFrame[ Math.floor( firstFrame.length / 2 ) ];
	console.log( `WASM decode (${r.file}: ${r.nodes} nodes × ${r.frames} frames, ${r.rbCount} RBs, ${r.unCount} UNs, ${r.bytes} bytes)` );
	console.log( `  frameInto, all frames:      ${( r.nodeFramesPerSecond / 1e6 ).toFixed( 1 )} M node-frames/s (${r.msPerFrame.toFixed( 3 )} ms/frame, target ≥ 150 M)` );
	console.log( `  parse (whole file):         ${r.parseMs.toFixed( 1 )} ms (${r.parseMBps.toFixed( 1 )} MB/s)` );
	console.log( `  parse + every frame once:   ${( r.allFramesIncludingParseNodeFramesPerSecond / 1e6 ).toFixed( 1 )} M node-frames/s` );
	console.log( `  GPU-path data per frame:    ${r.gpuPathMsPerFrame.toFixed( 4 )} ms (RB transforms + UN positions)` );
	console.log( `First rendered frame, demo scene on localhost: median ${median.toFixed( 0 )} ms over ${runs} loads (${firstFrame.map( ( v ) => v.toFixed( 0 ) ).join( ', ' )}; target < 1000 ms)` );
	console.log( JSON.stringify( { wasmDecode: r, firstFrameMs: { median, runs: firstFrame } } ) );

} finally {

	await browser.close();
	server.close();

}
