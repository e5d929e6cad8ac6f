// Phones and tablets (Playwright's device descriptors, run in chromium), on the viewer page (a
// full-window <crb-player>): the controls are on screen and touch-sized, play/pause answers a
// tap, the timeline follows a touch drag, a one-finger drag on the view orbits the camera, a
// pinch zooms, a two-finger drag pans, a double tap frames the content again, and
// devicePixelRatio is capped.
import { test, expect, devices } from '@playwright/test';
import { watchErrors, openViewer, state, waitState } from './helpers.mjs';

/** A descriptor without its browser choice: these run in Debian's chromium whatever it says. */
const device = ( name ) => {

	const { defaultBrowserType, ...rest } = devices[ name ];
	return rest;

};

/**
 * A drag of one finger or more by CDP touch events (what a phone sends), in `steps` moves:
 * finger k goes from `from[ k ]` to `to[ k ]`.
 */
async function touchGesture( page, from, to, steps = 8 ) {

	const cdp = await page.context().newCDPSession( page );
	const at = ( t ) => from.map( ( p, k ) => ( { x: p.x + ( to[ k ].x - p.x ) * t, y: p.y + ( to[ k ].y - p.y ) * t, id: k } ) );
	await cdp.send( 'Input.dispatchTouchEvent', { type: 'touchStart', touchPoints: at( 0 ) } );
	for ( let i = 1; i <= steps; i ++ ) await cdp.send( 'Input.dispatchTouchEvent', { type: 'touchMove', touchPoints: at( i / steps ) } );
	await cdp.send( 'Input.dispatchTouchEvent', { type: 'touchEnd', touchPoints: [] } );
	await cdp.detach();

}

const touchDrag = ( page, from, to ) => touchGesture( page, [ from ], [ to ] );

/** Two taps sent back to back (a loaded page must not stretch them past the 300 ms window). */
async function doubleTap( page, x, y ) {

	const cdp = await page.context().newCDPSession( page );
	const send = ( type ) => cdp.send( 'Input.dispatchTouchEvent', { type, touchPoints: type === 'touchEnd' ? [] : [ { x, y } ] } );
	await Promise.all( [ send( 'touchStart' ), send( 'touchEnd' ), send( 'touchStart' ), send( 'touchEnd' ) ] );
	await cdp.detach();

}

/** Camera distance to the orbit target, and the target. */
const orbit = ( page ) => page.evaluate( () => {

	const v = window.__crbViewer;
	return { distance: v.camera.position.distanceTo( v.controls.target ), target: v.controls.target.toArray() };

} );

const CONTROLS = [ '#play-button', '#timeline', '#speed', '#color-mode', 'label:has(#loop)', '#framing', 'label:has(#flat)', '#fit-button', '#record-button', '#options-button', '#open-button', '#stats-button' ];

for ( const name of [ 'Pixel 7', 'iPhone 14', 'iPad Mini', 'Galaxy Tab S4' ] ) {

	test.describe( name, () => {

		test.use( device( name ) );

		test( `controls on screen and usable by touch (${name})`, async ( { page } ) => {

			test.setTimeout( 150_000 ); // SwiftShader draws a tablet's 3 Mpx canvas at a few frames a second

			const errors = watchErrors( page );
			await openViewer( page, 'demo.crb' );
			await waitState( page, ( s ) => s.complete && s.frame >= 0 );
			const vp = page.viewportSize();

			// Every control visible (the options behind their button), inside the viewport, at
			// least 40 px tall (44 px targets).
			await page.tap( '#options-button' );
			await expect( page.locator( '#options' ) ).toBeVisible();
			for ( const sel of CONTROLS ) {

				const box = await page.locator( sel ).boundingBox();
				expect( box, sel ).not.toBeNull();
				expect( box.x, `${sel} left edge` ).toBeGreaterThanOrEqual( 0 );
				expect( box.y, `${sel} top edge` ).toBeGreaterThanOrEqual( 0 );
				expect( box.x + box.width, `${sel} right edge` ).toBeLessThanOrEqual( vp.width + 0.5 );
				expect( box.y + box.height, `${sel} bottom edge` ).toBeLessThanOrEqual( vp.height + 0.5 );
				expect( box.height, `${sel} height` ).toBeGreaterThanOrEqual( 40 );

			}

			expect( await page.evaluate( () => document.documentElement.scrollWidth <= window.innerWidth ) ).toBe( true );
			await page.tap( '#options-button' );
			await expect( page.locator( '#options' ) ).toBeHidden();
			// devicePixelRatio is capped at 2.
			const ratio = await page.evaluate( () => [ window.devicePixelRatio, window.__crbViewer.renderer.getPixelRatio() ] );
			expect( ratio[ 1 ] ).toBe( Math.min( ratio[ 0 ], 2 ) );

			// Tap pause, tap play.
			expect( ( await state( page ) ).playing ).toBe( true );
			await page.tap( '#play-button' );
			await waitState( page, ( s ) => ! s.playing );
			await expect( page.locator( '#play-button' ) ).toHaveAttribute( 'aria-label', 'Play' );
			await page.tap( '#play-button' );
			await waitState( page, ( s ) => s.playing );
			await page.tap( '#play-button' );
			await waitState( page, ( s ) => ! s.playing );

			// Drag the timeline's thumb with a finger to three quarters of the track.
			const track = await page.locator( '#timeline' ).boundingBox();
			const frames = ( await state( page ) ).frames;
			await page.evaluate( () => window.__crbViewer.seek( 0 ) );
			await waitState( page, ( s ) => s.frame === 0 );
			const thumb = 14; // half the thumb's width: the range's ends are inset by it
			const y = track.y + track.height / 2;
			await touchDrag( page, { x: track.x + thumb, y }, { x: track.x + thumb + 0.75 * ( track.width - 2 * thumb ), y } );
			await waitState( page, ( s ) => s.frame > 0 && s.frame === s.targetFrame );
			const s = await state( page );
			expect( s.playing ).toBe( false );
			expect( Math.abs( s.frame - 0.75 * ( frames - 1 ) ), `frame ${s.frame} after dragging to 3/4` ).toBeLessThanOrEqual( 0.06 * frames );
			await expect( page.locator( '#frame-label' ) ).toHaveText( `${s.frame + 1} / ${frames}` );

			// A one-finger drag on the view orbits the camera.
			const before = await page.evaluate( () => window.__crbViewer.camera.position.toArray() );
			await touchDrag( page, { x: vp.width * 0.3, y: vp.height * 0.35 }, { x: vp.width * 0.7, y: vp.height * 0.4 } );
			await page.waitForTimeout( 300 );
			const after = await page.evaluate( () => window.__crbViewer.camera.position.toArray() );
			expect( Math.hypot( ...after.map( ( v, i ) => v - before[ i ] ) ) ).toBeGreaterThan( 0.05 );

			// Pinch: two fingers apart zoom in; together, out.
			const cx = vp.width / 2, cy = vp.height * 0.4, d = Math.min( vp.width, vp.height ) * 0.12;
			const start = await orbit( page );
			await touchGesture( page, [ { x: cx - d, y: cy }, { x: cx + d, y: cy } ], [ { x: cx - 2.5 * d, y: cy }, { x: cx + 2.5 * d, y: cy } ] );
			await page.waitForTimeout( 400 );
			const pinched = await orbit( page );
			expect( pinched.distance, 'pinch out zooms in' ).toBeLessThan( start.distance * 0.8 );
			await touchGesture( page, [ { x: cx - 2.5 * d, y: cy }, { x: cx + 2.5 * d, y: cy } ], [ { x: cx - d, y: cy }, { x: cx + d, y: cy } ] );
			await page.waitForTimeout( 400 );
			expect( ( await orbit( page ) ).distance, 'pinch in zooms out' ).toBeGreaterThan( pinched.distance * 1.2 );

			// Two fingers moving together pan: the target moves, the distance stays.
			const beforePan = await orbit( page );
			await touchGesture( page, [ { x: cx - d, y: cy }, { x: cx + d, y: cy } ], [ { x: cx - d + 2 * d, y: cy + d }, { x: cx + d + 2 * d, y: cy + d } ] );
			await page.waitForTimeout( 400 );
			const panned = await orbit( page );
			expect( Math.hypot( ...panned.target.map( ( v, i ) => v - beforePan.target[ i ] ) ), 'two-finger drag pans' ).toBeGreaterThan( 0.05 * beforePan.distance );
			expect( Math.abs( panned.distance - beforePan.distance ) ).toBeLessThan( 0.1 * beforePan.distance );

			// A double tap frames the content again (after a pinch in, the camera comes back out).
			await touchGesture( page, [ { x: cx - d, y: cy }, { x: cx + d, y: cy } ], [ { x: cx - 3 * d, y: cy }, { x: cx + 3 * d, y: cy } ] );
			await page.waitForTimeout( 400 );
			const close = await orbit( page );
			await doubleTap( page, cx, cy );
			await page.waitForTimeout( 400 );
			expect( ( await orbit( page ) ).distance, 'double tap frames the content' ).toBeGreaterThan( close.distance * 1.3 );

			// The stats panel opens and closes by tap, and fits the screen.
			const stats = page.locator( '#stats' );
			const wasOpen = await stats.isVisible();
			await page.tap( '#stats-button' );
			await expect( stats ).toBeVisible( { visible: ! wasOpen } );
			if ( ! wasOpen ) {

				const box = await stats.boundingBox();
				expect( box.x + box.width ).toBeLessThanOrEqual( vp.width + 0.5 );

			}

			errors.check();

		} );

	} );

}
