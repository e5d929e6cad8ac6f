// The viewer in headless chromium: playback, bit-exact frames, pictures, colour modes,
// streaming, the decoder's warm-up, the ways to open a file, and damaged files.
import { test, expect } from '@playwright/test';
import fs from 'node:fs';
import path from 'node:path';
import { DEFAULT_DIR, nativeFrames } from './fixtures.mjs';
import {
	watchErrors, openViewer, state, waitState, waitFrameShown, pagePositions, nativeFrame,
	firstMismatch, viewShot, pixelStats, scrubTo,
} from './helpers.mjs';

const native = {};
const nativeOf = ( name ) => ( native[ name ] ??= nativeFrames( DEFAULT_DIR, name ) );

test( 'plays the demo: the frame counter advances, no console errors', async ( { page } ) => {

	const errors = watchErrors( page );
	await openViewer( page, 'demo.crb' );
	await waitState( page, ( s ) => s.frame >= 0 );
	const first = Number( await page.locator( '#frame-label' ).getAttribute( 'data-frame' ) );
	await page.waitForTimeout( 1500 );
	const s = await state( page );
	expect( s.playing ).toBe( true );
	expect( s.path ).toBe( 'gpu' );
	const later = Number( await page.locator( '#frame-label' ).getAttribute( 'data-frame' ) );
	expect( later ).not.toBe( first );
	await expect( page.locator( '#frame-label' ) ).toHaveText( new RegExp( `^\\d+ / ${s.frames}$` ) );
	// Stats are filled in.
	await expect( page.locator( '#stat-nodes' ) ).toHaveText( s.frames ? /\d/ : /–/ );
	await expect( page.locator( '#stat-ratio' ) ).toHaveText( /×$/ );
	await expect( page.locator( '#stat-decode' ) ).toHaveText( /ms\/frame/ );
	// Keyboard: space pauses, an arrow steps one frame.
	await page.locator( '#view' ).click();
	await page.keyboard.press( ' ' );
	await waitState( page, ( st ) => ! st.playing && st.frame === st.targetFrame );
	const paused = ( await state( page ) ).frame;
	await page.keyboard.press( paused > 0 ? 'ArrowLeft' : 'ArrowRight' );
	await waitState( page, `( st ) => st.frame === ${paused > 0 ? paused - 1 : paused + 1}` );
	errors.check();

} );

test( 'the unbundled modules (?dev, three.js through the import map) play too', async ( { page } ) => {

	const errors = watchErrors( page );
	await openViewer( page, 'demo.crb', '&dev' );
	await waitState( page, ( s ) => s.frame >= 0 && s.complete );
	await page.waitForTimeout( 500 );
	expect( ( await state( page ) ).frame ).toBeGreaterThan( 0 );
	errors.check();

} );

for ( const pathMode of [ 'gpu', 'cpu' ] ) {

	test( `scrubbing to frame f shows frame f, bit-identical to the native decode (${pathMode} path)`, async ( { page } ) => {

		const errors = watchErrors( page );
		await openViewer( page, 'demo.crb', `&autoplay=0${pathMode === 'cpu' ? '&path=cpu' : ''}` );
		await waitState( page, ( s ) => s.complete && s.frame >= 0 );
		expect( ( await state( page ) ).path ).toBe( pathMode );
		const nat = nativeOf( 'demo' );
		for ( const f of [ 77, 3, nat.frames - 1, 0 ] ) {

			await scrubTo( page, f );
			await waitFrameShown( page, f );
			await expect( page.locator( '#frame-label' ) ).toHaveText( `${f + 1} / ${nat.frames}` );
			const got = await pagePositions( page );
			const want = nativeFrame( nat, f );
			expect( firstMismatch( got, want ), `frame ${f}: first differing float` ).toBe( - 1 );

		}

		errors.check();

	} );

}

test( 'a file slow to come: the worker warms the decoder up meanwhile, and the frames are still bit-identical', async ( { page } ) => {

	const errors = watchErrors( page );
	// Held long enough for the worker to be ready well before the bytes, even on a loaded machine.
	await page.route( '**/data/demo.crb', async ( route ) => {

		await new Promise( ( resolve ) => setTimeout( resolve, 3000 ) );
		await route.continue();

	} );
	await openViewer( page, 'demo.crb', '&autoplay=0' );
	await waitState( page, ( s ) => s.complete && s.frame >= 0 );
	const timing = await page.evaluate( () => window.__crbViewer.loader.timing );
	expect( timing.warmUpStart, 'the warm-up started after the module was ready' ).toBeGreaterThanOrEqual( timing.wasmReady );
	expect( timing.warmUpEnd, 'and stopped by the time the bytes came' ).toBeLessThanOrEqual( timing.firstBytes );
	const nat = nativeOf( 'demo' );
	for ( const f of [ 5, nat.frames - 1 ] ) {

		await scrubTo( page, f );
		await waitFrameShown( page, f );
		expect( firstMismatch( await pagePositions( page ), nativeFrame( nat, f ) ), `frame ${f}: first differing float` ).toBe( - 1 );

	}

	errors.check();

} );

test( 'screenshots are not blank and differ between distant frames', async ( { page } ) => {

	const errors = watchErrors( page );
	await openViewer( page, 'demo.crb', '&autoplay=0' );
	await waitState( page, ( s ) => s.complete && s.frame >= 0 );
	const shots = [];
	for ( const f of [ 5, 95 ] ) {

		await scrubTo( page, f );
		await waitFrameShown( page, f );
		shots.push( await viewShot( page ) );

	}

	fs.mkdirSync( 'target/playwright-results', { recursive: true } );
	fs.writeFileSync( 'target/playwright-results/demo-frame-5.png', shots[ 0 ] );
	fs.writeFileSync( 'target/playwright-results/demo-frame-95.png', shots[ 1 ] );
	const s = await pixelStats( page, shots[ 0 ], shots[ 1 ] );
	expect( s.foreground, 'share of non-background pixels' ).toBeGreaterThan( 0.02 );
	expect( s.changed, 'share of pixels that changed between frames 5 and 95' ).toBeGreaterThan( 0.01 );
	errors.check();

} );

test( 'colour modes change the picture; GPU and CPU paths give the same picture', async ( { page } ) => {

	const errors = watchErrors( page );
	const shots = {};
	for ( const pathMode of [ 'gpu', 'cpu' ] ) {

		await openViewer( page, 'demo.crb', `&autoplay=0${pathMode === 'cpu' ? '&path=cpu' : ''}` );
		await waitState( page, ( s ) => s.complete && s.frame >= 0 );
		await scrubTo( page, 60 );
		await waitFrameShown( page, 60 );
		await page.locator( '#options-button' ).click();
		for ( const mode of [ 'original', 'rb', 'crb', 'un' ] ) {

			await page.locator( '#color-mode' ).selectOption( mode );
			await waitState( page, ( s ) => s.frame === 60 );
			await waitFrameShown( page, 60 );
			if ( mode === 'crb' ) await waitState( page, ( s ) => s.liveCrb !== null );
			await page.evaluate( () => new Promise( ( r ) => requestAnimationFrame( () => requestAnimationFrame( r ) ) ) );
			shots[ `${pathMode}-${mode}` ] = await viewShot( page );

		}

	}

	const modes = [ 'original', 'rb', 'crb', 'un' ];
	for ( let i = 0; i < modes.length; i ++ ) {

		for ( let j = i + 1; j < modes.length; j ++ ) {

			const s = await pixelStats( page, shots[ `gpu-${modes[ i ]}` ], shots[ `gpu-${modes[ j ]}` ] );
			expect( s.changed, `${modes[ i ]} vs ${modes[ j ]}` ).toBeGreaterThan( 0.005 );

		}

	}

	for ( const mode of modes ) {

		const s = await pixelStats( page, shots[ `gpu-${mode}` ], shots[ `cpu-${mode}` ] );
		expect( s.changed, `GPU vs CPU path, ${mode}` ).toBeLessThan( 0.002 );

	}

	errors.check();

} );

test( 'a colour change while a frame is on its way still gets that frame\'s live CRBs', async ( { page } ) => {

	const errors = watchErrors( page );
	await openViewer( page, 'demo.crb', '&autoplay=0' );
	await waitState( page, ( s ) => s.complete && s.frame >= 0 );
	// Scrub and switch to 'crb' in the same task: the switch finds the scrub's request in flight.
	await page.evaluate( () => window.__crbViewer.seek( 70 ).setColorMode( 'crb' ) );
	await waitState( page, ( s ) => s.frame === 70 && s.liveCrb !== null, 10_000 );
	await expect( page.locator( '#stat-crbs' ) ).toHaveText( /^\d+ \(\d+ total\)$/ );
	errors.check();

} );

test( 'a point scene without faces or colours renders', async ( { page } ) => {

	const errors = watchErrors( page );
	await openViewer( page, 'points.crb', '&autoplay=0' );
	await waitState( page, ( s ) => s.complete && s.frame >= 0 );
	await scrubTo( page, 40 );
	await waitFrameShown( page, 40 );
	const got = await pagePositions( page );
	expect( firstMismatch( got, nativeFrame( nativeOf( 'points' ), 40 ) ) ).toBe( - 1 );
	const s = await pixelStats( page, await viewShot( page ) );
	expect( s.foreground ).toBeGreaterThan( 0.005 );
	errors.check();

} );

test( 'streams: playback starts before the download ends, with progress shown', async ( { page } ) => {

	test.setTimeout( 60_000 );

	const errors = watchErrors( page );
	// Record what the progress overlay (in the player's shadow DOM) showed, however briefly (it
	// gives way to the first frame).
	await page.addInitScript( () => {

		window.__progressSeen = [];
		customElements.whenDefined( 'crb-player' ).then( () => {

			const root = document.querySelector( 'crb-player' ).shadowRoot;
			new MutationObserver( () => {

				const el = root.getElementById( 'progress' );
				if ( el && ! el.hidden ) window.__progressSeen.push( root.getElementById( 'progress-label' ).textContent );

			} ).observe( root, { subtree: true, attributes: true, childList: true, characterData: true } );

		} );

	} );
	// The server sends this file at about 40 KiB/s, in 16 KiB pieces.
	await openViewer( page, 'demo.crb?throttle=4' );
	await waitState( page, ( s ) => s.frame >= 0 );
	const seen = await page.evaluate( () => window.__progressSeen );
	expect( seen.some( ( t ) => /^Loading .+ of .+/.test( t ) ), `progress texts: ${seen.slice( 0, 5 )}` ).toBe( true );
	const early = await state( page );
	expect( early.complete, 'first frame shown before the file was complete' ).toBe( false );
	expect( early.bytesLoaded ).toBeLessThan( early.bytesTotal );
	expect( early.framesReady ).toBeLessThan( early.frames );
	await waitState( page, ( s ) => s.complete );
	const done = await state( page );
	expect( done.framesReady ).toBe( done.frames );
	errors.check();

} );

test( 'opens a file from the file picker', async ( { page } ) => {

	const errors = watchErrors( page );
	await openViewer( page, 'demo.crb' );
	await waitState( page, ( s ) => s.frame >= 0 );
	await page.locator( '#file-input' ).setInputFiles( path.join( DEFAULT_DIR, 'points.crb' ) );
	await waitState( page, ( s ) => s.fileName === 'points.crb' && s.frame >= 0 && s.header && true );
	const s = await state( page );
	expect( s.frames ).toBe( nativeOf( 'points' ).frames );
	errors.check();

} );

test( 'opens a file dropped on the page', async ( { page } ) => {

	const errors = watchErrors( page );
	await openViewer( page, 'demo.crb' );
	await waitState( page, ( s ) => s.frame >= 0 );
	const bytes = fs.readFileSync( path.join( DEFAULT_DIR, 'points.crb' ) ).toString( 'base64' );
	const dataTransfer = await page.evaluateHandle( ( b64 ) => {

		const dt = new DataTransfer();
		const u8 = Uint8Array.from( atob( b64 ), ( c ) => c.charCodeAt( 0 ) );
		dt.items.add( new File( [ u8 ], 'dropped.crb', { type: 'application/octet-stream' } ) );
		return dt;

	}, bytes );
	await page.dispatchEvent( '#view', 'dragenter', { dataTransfer } );
	await expect( page.locator( '#drop-overlay' ) ).toBeVisible();
	await page.dispatchEvent( '#view', 'drop', { dataTransfer } );
	await waitState( page, ( s ) => s.fileName === 'dropped.crb' && s.frame >= 0 );
	await expect( page.locator( '#drop-overlay' ) ).toBeHidden();
	expect( ( await state( page ) ).frames ).toBe( nativeOf( 'points' ).frames );
	errors.check();

} );

const damaged = [
	{ file: 'truncated.crb', text: /incomplete \(truncated\)/, detail: /truncated file/, plays: true },
	{ file: 'truncated-early.crb', text: /incomplete \(truncated\)/, detail: /truncated file/, plays: false },
	{ file: 'corrupt.crb', text: /corrupt/, detail: /CRC-32 mismatch/, plays: true },
	{ file: 'corrupt-header.crb', text: /corrupt/, detail: /HEAD/, plays: false },
	{ file: 'not-crb.crb', text: /not a \.crb file/, detail: /bad signature/, plays: false },
	{ file: 'missing.crb', text: /Could not open/, detail: /HTTP 404/, plays: false },
];

for ( const d of damaged ) {

	test( `a damaged file (${d.file}) shows a clear message, no uncaught exception`, async ( { page } ) => {

		const pageErrors = [];
		page.on( 'pageerror', ( e ) => pageErrors.push( e.message ) );
		await openViewer( page, d.file );
		const message = page.locator( '#message' );
		await expect( message ).toBeVisible();
		await expect( message ).toHaveText( d.text );
		await expect( message.locator( 'code' ) ).toHaveText( d.detail );
		const s = await state( page );
		expect( s.error ).toMatch( /^(crb-decoder|decoder-worker|crb-loader): / );
		if ( d.plays ) {

			// The frames before the damage were shown, and the page keeps working.
			await waitState( page, ( st ) => st.frame >= 0 );

		} else {

			expect( s.frame ).toBe( - 1 );
			await expect( page.locator( '#progress' ) ).toBeHidden();

		}

		await page.waitForTimeout( 300 );
		expect( pageErrors ).toEqual( [] );

	} );

}
