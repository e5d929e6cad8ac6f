// Shared helpers of the web viewer tests.
import { expect } from '@playwright/test';

/** Records console errors and uncaught page errors; `check()` fails the test if any. */
export function watchErrors( page ) {

	const errors = [];
	page.on( 'console', ( m ) => {

		if ( m.type() === 'error' ) errors.push( 'console: ' + m.text() );

	} );
	page.on( 'pageerror', ( e ) => errors.push( 'pageerror: ' + e.message ) );
	return { errors, check: () => expect( errors, errors.join( '\n' ) ).toEqual( [] ) };

}

/** Opens the viewer on a file under /data/; resolves once the viewer object exists. */
export async function openViewer( page, file, extra = '' ) {

	await page.goto( `/?file=${encodeURIComponent( 'data/' + file )}${extra}` );
	await page.waitForFunction( () => window.__crbViewer !== undefined );

}

/** The viewer's state (see CrbViewer.state), without the header. */
export function state( page ) {

	return page.evaluate( () => {

		const s = window.__crbViewer.state();
		delete s.header;
		return s;

	} );

}

/** Waits until the viewer state satisfies `fn` (a function of the state, run in the page). */
export async function waitState( page, fn, timeout = 30_000 ) {

	await page.waitForFunction( `(${fn})(window.__crbViewer.state())`, null, { timeout } );

}

/** Resolves once frame f is on screen. */
export async function waitFrameShown( page, f ) {

	await page.evaluate( ( frame ) => window.__crbViewer.whenFrameShown( frame ), f );

}

/**
 * The positions the page draws now, as a Buffer of little-endian f32: the viewer page's, or
 * those of the `<crb-player>` matching `playerSel`.
 */
export async function pagePositions( page, playerSel = null ) {

	const b64 = await page.evaluate( ( sel ) => {

		const viewer = sel === null ? window.__crbViewer : document.querySelector( sel ).viewer;
		const a = viewer.currentPositions();
		const u8 = new Uint8Array( a.buffer, a.byteOffset, a.byteLength );
		let s = '';
		for ( let i = 0; i < u8.length; i += 0x8000 ) s += String.fromCharCode.apply( null, u8.subarray( i, i + 0x8000 ) );
		return btoa( s );

	}, playerSel );
	return Buffer.from( b64, 'base64' );

}

/** Frame f of a native decode ({nodes, data}) as a Buffer. */
export function nativeFrame( native, f ) {

	const n = native.nodes * 3;
	const a = native.data.subarray( f * n, ( f + 1 ) * n );
	return Buffer.from( a.buffer, a.byteOffset, a.byteLength );

}

/** Index of the first differing f32 of two buffers, or -1. */
export function firstMismatch( a, b ) {

	if ( a.length !== b.length ) return - 2;
	for ( let i = 0; i < a.length; i += 4 ) if ( a.readUInt32LE( i ) !== b.readUInt32LE( i ) ) return i / 4;
	return - 1;

}

/** A screenshot of the 3D view alone (page overlays hidden), PNG. */
export function viewShot( page ) {

	return page.locator( '#view canvas' ).screenshot( { style: '#topbar, #stats, #stats-button, #controls, #options, #progress { visibility: hidden !important; }' } );

}

/**
 * Pixel statistics of PNGs, computed in the page: for `a`, the fraction of pixels that are not
 * the background; with `b`, the fraction of pixels whose colour differs by more than `tol`.
 */
export function pixelStats( page, a, b = null, tol = 24 ) {

	return page.evaluate( async ( [ a64, b64, tol ] ) => {

		const decode = async ( s ) => {

			const bytes = Uint8Array.from( atob( s ), ( c ) => c.charCodeAt( 0 ) );
			const bmp = await createImageBitmap( new Blob( [ bytes ], { type: 'image/png' } ) );
			const c = new OffscreenCanvas( bmp.width, bmp.height );
			const ctx = c.getContext( '2d' );
			ctx.drawImage( bmp, 0, 0 );
			return ctx.getImageData( 0, 0, bmp.width, bmp.height ).data;

		};

		const pa = await decode( a64 );
		const bg = [ 0x15, 0x18, 0x1d ];
		let fg = 0;
		for ( let i = 0; i < pa.length; i += 4 ) {

			if ( Math.abs( pa[ i ] - bg[ 0 ] ) + Math.abs( pa[ i + 1 ] - bg[ 1 ] ) + Math.abs( pa[ i + 2 ] - bg[ 2 ] ) > 12 ) fg ++;

		}

		const out = { foreground: fg / ( pa.length / 4 ) };
		if ( b64 ) {

			const pb = await decode( b64 );
			if ( pb.length !== pa.length ) return { ...out, changed: 1 };
			let changed = 0;
			for ( let i = 0; i < pa.length; i += 4 ) {

				if ( Math.max( Math.abs( pa[ i ] - pb[ i ] ), Math.abs( pa[ i + 1 ] - pb[ i + 1 ] ), Math.abs( pa[ i + 2 ] - pb[ i + 2 ] ) ) > tol ) changed ++;

			}

			out.changed = changed / ( pa.length / 4 );

		}

		return out;

	}, [ a.toString( 'base64' ), b ? b.toString( 'base64' ) : null, tol ] );

}

/**
 * Scrubs the timeline to frame f exactly: sets the range input's value and fires the `input`
 * event a drag fires (Playwright's fill() does not move a range input). Real pointer and
 * touch drags are exercised in devices.spec.mjs.
 */
export async function scrubTo( page, f ) {

	await page.locator( '#timeline' ).evaluate( ( el, frame ) => {

		el.value = String( frame );
		el.dispatchEvent( new Event( 'input', { bubbles: true } ) );
		el.dispatchEvent( new Event( 'change', { bubbles: true } ) );

	}, f );

}

/** A blank page with the package loaded; `add( attrs )` in the page appends a player. */
export async function packagePage( page ) {

	await page.goto( '/blank.html' );
	await page.evaluate( async () => {

		await import( '/dist/crb-player.js' );
		window.add = ( attrs, id = 'p' ) => {

			const p = document.createElement( 'crb-player' );
			p.id = id;
			p.style.width = '480px';
			p.style.height = '320px';
			window.events = [];
			for ( const type of [ 'load', 'progress', 'frame', 'ended', 'error' ] ) {

				// On the document: the events bubble out of the element.
				document.addEventListener( type, ( e ) => {

					if ( e.target === p ) window.events.push( { type, detail: JSON.parse( JSON.stringify( e.detail ) ), composed: e.composed } );

				} );

			}

			for ( const [ k, v ] of Object.entries( attrs ) ) p.setAttribute( k, v );
			document.body.append( p );
			return p;

		};

	} );

}

/** Evaluates `expression` in the page with `p` the player `sel`. */
export const player = ( page, sel = '#p' ) => ( expression ) => page.evaluate( ( [ s, e ] ) => {

	const p = document.querySelector( s ); // eslint-disable-line no-unused-vars
	return eval( e );

}, [ sel, expression ] );
