// Phones and tablets (Playwright's device descriptors, run in chromium): the controls are on
// screen and touch-sized, play/pause answers a tap, the timeline follows a touch drag, a
// one-finger drag on the view orbits the camera, and devicePixelRatio is capped.
import { test, expect, devices } from '@playwright/test';
import { watchErrors, openViewer, state, waitState } from './helpers.mjs';

/** A descriptor without its browser choice: these run in Debian's chromium whatever it says. */
const device = ( name ) => {

	const { defaultBrowserType, ...rest } = devices[ name ];
	return rest;

};

/** A one-finger drag by CDP touch events (what a phone sends), in `steps` moves. */
async function touchDrag( page, from, to, steps = 12 ) {

	const cdp = await page.context().newCDPSession( page );
	await cdp.send( 'Input.dispatchTouchEvent', { type: 'touchStart', touchPoints: [ { x: from.x, y: from.y } ] } );
	for ( let i = 1; i <= steps; i ++ ) {

		const x = from.x + ( to.x - from.x ) * i / steps;
		const y = from.y + ( to.y - from.y ) * i / steps;
		await cdp.send( 'Input.dispatchTouchEvent', { type: 'touchMove', touchPoints: [ { x, y } ] } );

	}

	await cdp.send( 'Input.dispatchTouchEvent', { type: 'touchEnd', touchPoints: [] } );
	await cdp.detach();

}

const CONTROLS = [ '#play-button', '#timeline', '#speed', '#color-mode', 'label.check', '#open-button', '#stats-button' ];

for ( const name of [ 'Pixel 7', 'iPhone 14', 'iPad Mini', 'Galaxy Tab S4' ] ) {

	test.describe( name, () => {

		test.use( device( name ) );

		test( `controls on screen and usable by touch (${name})`, async ( { page } ) => {

			const errors = watchErrors( page );
			await openViewer( page, 'demo.crb' );
			await waitState( page, ( s ) => s.complete && s.frame >= 0 );
			const vp = page.viewportSize();

			// Every control visible, inside the viewport, at least 40 px tall (44 px targets).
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
