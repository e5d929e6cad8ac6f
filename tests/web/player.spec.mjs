// <crb-player> on pages of its own: two players (one below the fold), players added and removed
// by script (their workers and WebGL contexts counted), the events and their payloads,
// attribute changes, the WebGL context budget, keyboard, camera framing, shading, recording.
import { test, expect } from '@playwright/test';
import fs from 'node:fs';
import path from 'node:path';
import { DEFAULT_DIR, nativeFrames } from './fixtures.mjs';
import { watchErrors, pixelStats, packagePage, player } from './helpers.mjs';

/** Counts the page's WebGL contexts: `window.__liveContexts()` is how many are not lost. */
async function countContexts( page ) {

	await page.addInitScript( () => {

		const contexts = [];
		const getContext = HTMLCanvasElement.prototype.getContext;
		HTMLCanvasElement.prototype.getContext = function ( type, ...rest ) {

			const ctx = getContext.call( this, type, ...rest );
			if ( ctx && /webgl/.test( type ) && ! contexts.includes( ctx ) ) contexts.push( ctx );
			return ctx;

		};

		window.__liveContexts = () => contexts.filter( ( c ) => ! c.isContextLost() ).length;

	} );

}

const shot = ( page, sel = '#p' ) => page.locator( `${sel} >> #view canvas` ).screenshot();

test( 'two players on a page (one below the fold) and a third added and removed by script: in view they play, out of view they pause; one decoder module; no worker or context left', async ( { page } ) => {

	const errors = watchErrors( page );
	await countContexts( page );
	const wasm = [];
	page.on( 'request', ( r ) => { if ( r.url().endsWith( '.wasm' ) ) wasm.push( r.url() ); } );
	await page.goto( '/embed.html' );
	const first = player( page, '#first' ), second = player( page, '#second' );
	await page.waitForFunction( () => document.querySelector( '#first' ).currentFrame >= 0 );
	// The second downloads at once (its header is in) but has not drawn: no context, no clock.
	await page.waitForFunction( () => document.querySelector( '#second' ).frames > 0 );
	const a = await first( 'p.currentFrame' );
	await page.waitForTimeout( 1000 );
	expect( await first( 'p.playing' ) ).toBe( true );
	expect( await first( 'p.currentFrame' ) ).not.toBe( a );
	expect( await second( '[ p.playing, p.currentFrame, p.viewer === null ]' ) ).toEqual( [ false, - 1, true ] );

	await page.locator( '#second' ).scrollIntoViewIfNeeded();
	await page.waitForFunction( () => document.querySelector( '#second' ).currentFrame >= 0 && document.querySelector( '#second' ).playing );
	await page.waitForFunction( () => ! document.querySelector( '#first' ).playing );
	const paused = await first( 'p.currentFrame' );
	await page.waitForTimeout( 800 );
	expect( await first( 'p.currentFrame' ), 'the player out of view stays on its frame' ).toBe( paused );
	const b = await second( 'p.currentFrame' );
	await page.waitForTimeout( 800 );
	expect( await second( 'p.currentFrame' ) ).not.toBe( b );

	// Back up: the first resumes (it was playing when it left the view).
	await page.locator( '#first' ).scrollIntoViewIfNeeded();
	await page.waitForFunction( () => document.querySelector( '#first' ).playing );

	// A third, added by script at the top and removed again: its worker and context go with it.
	expect( page.workers() ).toHaveLength( 2 );
	const contexts = await page.evaluate( () => window.__liveContexts() );
	await page.evaluate( () => {

		const p = document.createElement( 'crb-player' );
		p.id = 'third';
		p.src = 'data/points.crb';
		p.autoplay = true;
		document.body.prepend( p );

	} );
	await page.locator( '#third' ).scrollIntoViewIfNeeded(); // scroll anchoring kept #first in view
	await page.waitForFunction( () => document.querySelector( '#third' ).playing && document.querySelector( '#third' ).currentFrame >= 0 );
	expect( page.workers() ).toHaveLength( 3 );
	expect( await page.evaluate( () => window.__liveContexts() ) ).toBe( contexts + 1 );
	await page.evaluate( () => document.querySelector( '#third' ).remove() );
	await expect.poll( () => page.workers().length ).toBe( 2 );
	await expect.poll( () => page.evaluate( () => window.__liveContexts() ) ).toBe( contexts );
	expect( wasm, 'the .wasm is fetched once for the page' ).toHaveLength( 1 );
	errors.check();

} );

test( 'a player added and removed by script: plays, survives a move, and leaves no worker or WebGL context behind', async ( { page } ) => {

	const errors = watchErrors( page );
	await countContexts( page );
	await packagePage( page );
	const workers = page.workers().length;
	const contexts = await page.evaluate( () => window.__liveContexts() );
	await page.evaluate( () => window.add( { src: '/data/demo.crb', autoplay: '' } ) );
	const p = player( page );
	await page.waitForFunction( () => document.querySelector( '#p' ).playing && document.querySelector( '#p' ).currentFrame >= 0 );
	expect( page.workers().length ).toBe( workers + 1 );
	expect( await page.evaluate( () => window.__liveContexts() ) ).toBe( contexts + 1 );

	// The canvas follows the element's size (ResizeObserver); the theme comes from CSS custom
	// properties set on the element (the canvas is transparent over --crb-background).
	await p( 'p.style.width = "320px", p.style.height = "200px", p.style.setProperty( "--crb-background", "rgb(200, 30, 40)" )' );
	await expect.poll( () => p( '[ p.viewer.renderer.domElement.width, p.viewer.renderer.domElement.height ]' ) ).toEqual( [ 320, 200 ] );
	expect( await p( 'getComputedStyle( p ).backgroundColor' ) ).toBe( 'rgb(200, 30, 40)' );
	const box = await page.locator( '#p' ).boundingBox();
	const corner = await page.screenshot( { clip: { x: box.x + 2, y: box.y + 2, width: 4, height: 4 } } );
	const red = await page.evaluate( async ( b64 ) => {

		const bmp = await createImageBitmap( new Blob( [ Uint8Array.from( atob( b64 ), ( c ) => c.charCodeAt( 0 ) ) ] ) );
		const ctx = new OffscreenCanvas( bmp.width, bmp.height ).getContext( '2d' );
		ctx.drawImage( bmp, 0, 0 );
		return [ ...ctx.getImageData( 0, 0, 1, 1 ).data.slice( 0, 3 ) ];

	}, corner.toString( 'base64' ) );
	expect( red, 'the background shows through the canvas' ).toEqual( [ 200, 30, 40 ] );

	// Moving the element in the DOM keeps its viewer and worker (no reload).
	await page.evaluate( () => {

		window.before = document.querySelector( '#p' ).viewer;
		const div = document.createElement( 'div' );
		document.body.append( div );
		div.append( document.querySelector( '#p' ) );

	} );
	await page.waitForTimeout( 400 );
	expect( await p( 'p.viewer === window.before && p.playing' ) ).toBe( true );
	expect( page.workers().length ).toBe( workers + 1 );

	await page.evaluate( () => { window.removed = document.querySelector( '#p' ); window.removed.remove(); } );
	await expect.poll( () => page.workers().length ).toBe( workers );
	await expect.poll( () => page.evaluate( () => window.__liveContexts() ) ).toBe( contexts );
	expect( await page.evaluate( () => window.removed.viewer ) ).toBeNull();
	errors.check();

} );

test( 'events: load, progress, frame and ended with their payloads; bubbling and composed', async ( { page } ) => {

	const errors = watchErrors( page );
	await packagePage( page );
	const nat = nativeFrames( DEFAULT_DIR, 'demo' );
	const size = fs.statSync( path.join( DEFAULT_DIR, 'demo.crb' ) ).size;
	await page.evaluate( () => window.add( { src: '/data/demo.crb', autoplay: '', speed: '4' } ) );
	await page.waitForFunction( () => window.events.some( ( e ) => e.type === 'ended' ), null, { timeout: 30_000 } );
	const events = await page.evaluate( () => window.events );
	const of = ( type ) => events.filter( ( e ) => e.type === type );
	expect( events.every( ( e ) => e.composed ) ).toBe( true );

	expect( of( 'load' ) ).toHaveLength( 1 );
	expect( of( 'load' )[ 0 ].detail.header ).toMatchObject( { frames: nat.frames, nodes: nat.nodes } );
	const progress = of( 'progress' ).map( ( e ) => e.detail );
	expect( progress.length ).toBeGreaterThan( 0 );
	for ( let i = 1; i < progress.length; i ++ ) {

		expect( progress[ i ].bytesLoaded ).toBeGreaterThanOrEqual( progress[ i - 1 ].bytesLoaded );
		expect( progress[ i ].framesReady ).toBeGreaterThanOrEqual( progress[ i - 1 ].framesReady );

	}

	expect( progress.at( - 1 ) ).toMatchObject( { bytesLoaded: size, bytesTotal: size, framesReady: nat.frames, frames: nat.frames, complete: true } );

	const frames = of( 'frame' ).map( ( e ) => e.detail.frame );
	expect( frames[ 0 ] ).toBe( 0 );
	expect( frames.length ).toBeGreaterThan( 3 );
	for ( let i = 1; i < frames.length; i ++ ) expect( frames[ i ], 'no loop: frames only go forward' ).toBeGreaterThan( frames[ i - 1 ] );
	expect( frames.at( - 1 ) ).toBe( nat.frames - 1 );
	expect( of( 'ended' ) ).toEqual( [ { type: 'ended', detail: { frame: nat.frames - 1 }, composed: true } ] );
	expect( await player( page )( '[ p.playing, p.currentFrame, p.frames ]' ) ).toEqual( [ false, nat.frames - 1, nat.frames ] );
	errors.check();

} );

const damaged = [
	{ file: 'corrupt-header.crb', type: 'corrupt', message: /^crb-decoder: .*HEAD/, text: /corrupt/ },
	{ file: 'not-crb.crb', type: 'format', message: /^crb-decoder: .*bad signature/, text: /not a \.crb file/ },
	{ file: 'truncated-early.crb', type: 'truncated', message: /^crb-decoder: truncated file/, text: /incomplete/ },
	{ file: 'missing.crb', type: 'network', message: /HTTP 404/, text: /Could not open/ },
];

test( 'a damaged src fires error with the decoder\'s message and shows it in the element', async ( { page } ) => {

	const pageErrors = [];
	page.on( 'pageerror', ( e ) => pageErrors.push( e.message ) );
	await packagePage( page );
	for ( const d of damaged ) {

		await page.evaluate( ( f ) => { document.querySelector( '#p' )?.remove(); window.add( { src: '/data/' + f } ); }, d.file );
		await page.waitForFunction( () => window.events.some( ( e ) => e.type === 'error' ) );
		const errorEvents = await page.evaluate( () => window.events.filter( ( e ) => e.type === 'error' ) );
		expect( errorEvents, d.file ).toHaveLength( 1 );
		expect( errorEvents[ 0 ].detail.type, d.file ).toBe( d.type );
		expect( errorEvents[ 0 ].detail.message, d.file ).toMatch( d.message );
		const message = page.locator( '#p >> #message' );
		await expect( message ).toBeVisible();
		await expect( message ).toHaveText( d.text );
		await expect( message.locator( 'code' ) ).toHaveText( errorEvents[ 0 ].detail.message );
		expect( await player( page )( 'p.stats.error' ) ).toBe( errorEvents[ 0 ].detail.message );

	}

	expect( pageErrors ).toEqual( [] );

} );

test( 'attribute changes apply live: color, speed, loop, controls, show-stats, shading, follow, path, poster, src', async ( { page } ) => {

	test.setTimeout( 90_000 );
	const errors = watchErrors( page );
	await packagePage( page );
	await page.evaluate( () => window.add( { src: '/data/demo.crb', controls: '' } ) );
	const p = player( page );
	await page.waitForFunction( () => document.querySelector( '#p' ).stats.complete && document.querySelector( '#p' ).currentFrame === 0 );
	expect( await p( 'p.playing' ), 'no autoplay: paused' ).toBe( false );
	await p( 'p.seek( 60 )' );
	const original = await shot( page );

	await p( 'p.setAttribute( "color", "rb" ), p.seek( 60 )' );
	expect( await p( 'p.viewer.colorMode' ) ).toBe( 'rb' );
	await expect( page.locator( '#p >> #color-mode' ) ).toHaveValue( 'rb' );
	expect( ( await pixelStats( page, original, await shot( page ) ) ).changed ).toBeGreaterThan( 0.005 );
	await p( 'p.color = "original"' );

	await p( 'p.setAttribute( "speed", "2" )' );
	expect( await p( 'p.viewer.speed' ) ).toBe( 2 );
	await expect( page.locator( '#p >> #speed' ) ).toHaveValue( '2' );
	await p( 'p.setAttribute( "loop", "" )' );
	expect( await p( 'p.viewer.loop' ) ).toBe( true );
	await expect( page.locator( '#p >> #loop' ) ).toBeChecked();
	await p( 'p.removeAttribute( "loop" )' );
	expect( await p( 'p.viewer.loop' ) ).toBe( false );

	await expect( page.locator( '#p >> #controls' ) ).toBeVisible();
	await p( 'p.removeAttribute( "controls" )' );
	await expect( page.locator( '#p >> #controls' ) ).toBeHidden();
	await expect( page.locator( '#p >> #stats-button' ) ).toBeHidden();
	await p( 'p.controls = true' );
	await expect( page.locator( '#p >> #controls' ) ).toBeVisible();
	await expect( page.locator( '#p >> #stats' ) ).toBeHidden();
	await p( 'p.setAttribute( "show-stats", "" )' );
	await expect( page.locator( '#p >> #stats' ) ).toBeVisible();
	await expect( page.locator( '#p >> #stat-nodes' ) ).toHaveText( '4,440' );
	await p( 'p.removeAttribute( "show-stats" )' );
	await expect( page.locator( '#p >> #stats' ) ).toBeHidden();

	// Shading: the deforming sheet (a small part of the view) looks different faceted; the
	// same frame drawn twice the same way does not change at all. Controls off for this.
	await p( 'p.controls = false' );
	const smooth = await shot( page );
	expect( ( await pixelStats( page, smooth, await shot( page ), 4 ) ).changed ).toBe( 0 );
	await p( 'p.setAttribute( "shading", "flat" )' );
	await page.evaluate( () => new Promise( ( r ) => requestAnimationFrame( () => requestAnimationFrame( r ) ) ) );
	expect( await p( 'p.viewer.shading' ) ).toBe( 'flat' );
	await expect( page.locator( '#p >> #flat' ) ).toBeChecked();
	expect( ( await pixelStats( page, smooth, await shot( page ), 4 ) ).changed ).toBeGreaterThan( 0.0004 );

	await p( 'p.follow = true' );
	expect( await p( 'p.viewer.follow' ) ).toBe( true );

	await p( 'p.setAttribute( "path", "cpu" )' );
	await page.waitForFunction( () => document.querySelector( '#p' ).stats.path === 'cpu' && document.querySelector( '#p' ).currentFrame === 60 );

	// A new src (slow, so the poster shows meanwhile): a new file, a new load event.
	await p( 'p.poster = "data:image/svg+xml," + encodeURIComponent( "<svg xmlns=\'http://www.w3.org/2000/svg\' width=\'4\' height=\'4\'><rect width=\'4\' height=\'4\' fill=\'red\'/></svg>" ); window.events = []' );
	await p( 'p.src = "/data/points.crb?throttle=2"' );
	await expect( page.locator( '#p >> #poster' ) ).toBeVisible();
	await page.waitForFunction( () => window.events.some( ( e ) => e.type === 'load' ) );
	expect( ( await page.evaluate( () => window.events.find( ( e ) => e.type === 'load' ) ) ).detail.header.frames ).toBe( nativeFrames( DEFAULT_DIR, 'points' ).frames );
	await page.waitForFunction( () => document.querySelector( '#p' ).currentFrame >= 0 );
	await expect( page.locator( '#p >> #poster' ) ).toBeHidden();
	expect( await p( 'p.stats.fileName' ) ).toBe( 'points.crb' );
	errors.check();

} );

test( 'past maxContexts, the player out of view longest gives its WebGL context back and gets it again in view', async ( { page } ) => {

	const errors = watchErrors( page );
	await countContexts( page );
	await page.goto( '/embed.html' );
	await page.evaluate( () => { customElements.get( 'crb-player' ).maxContexts = 1; } );
	const first = player( page, '#first' ), second = player( page, '#second' );
	// (Complete first: a seek is clamped to the frames decoded so far.)
	await page.waitForFunction( () => document.querySelector( '#first' ).currentFrame >= 0 && document.querySelector( '#first' ).stats.complete );
	await first( 'p.pause(), p.seek( 30 )' );
	const view = await first( 'p.viewer.getView()' );
	await page.locator( '#second' ).scrollIntoViewIfNeeded();
	await page.waitForFunction( () => document.querySelector( '#second' ).currentFrame >= 0 );
	expect( await first( 'p.viewer' ), 'the first player released its view' ).toBeNull();
	expect( await page.evaluate( () => window.__liveContexts() ) ).toBe( 1 );
	expect( page.workers().length, 'its decoded file stays in its worker' ).toBe( 2 );

	await page.locator( '#first' ).scrollIntoViewIfNeeded();
	await page.waitForFunction( () => document.querySelector( '#first' ).currentFrame === 30 );
	expect( await second( 'p.viewer' ) ).toBeNull();
	expect( await page.evaluate( () => window.__liveContexts() ) ).toBe( 1 );
	expect( await first( 'p.viewer.getView()' ), 'the camera is where it was' ).toEqual( view );
	errors.check();

} );

test( 'keyboard on the element: space plays and pauses, arrows step a frame, Home and End', async ( { page } ) => {

	const errors = watchErrors( page );
	await packagePage( page );
	await page.evaluate( () => window.add( { src: '/data/demo.crb', controls: '' } ) );
	const p = player( page );
	await page.waitForFunction( () => document.querySelector( '#p' ).stats.complete && document.querySelector( '#p' ).currentFrame === 0 );
	await page.locator( '#p' ).focus();
	await page.keyboard.press( ' ' );
	await page.waitForFunction( () => document.querySelector( '#p' ).playing );
	await page.keyboard.press( ' ' );
	await page.waitForFunction( () => ! document.querySelector( '#p' ).playing );
	await p( 'p.seek( 10 )' );
	await page.keyboard.press( 'ArrowRight' );
	await page.waitForFunction( () => document.querySelector( '#p' ).currentFrame === 11 );
	await page.keyboard.press( 'ArrowLeft' );
	await page.keyboard.press( 'ArrowLeft' );
	await page.waitForFunction( () => document.querySelector( '#p' ).currentFrame === 9 );
	await page.keyboard.press( 'End' );
	await page.waitForFunction( () => document.querySelector( '#p' ).currentFrame === document.querySelector( '#p' ).frames - 1 );
	await page.keyboard.press( 'Home' );
	await page.waitForFunction( () => document.querySelector( '#p' ).currentFrame === 0 );
	expect( await p( 'p.playing' ) ).toBe( false );
	errors.check();

} );

/**
 * How much of the view the content fills (largest NDC extent of its box, 2 = all) and where its
 * centre is. Playing, it is measured right after the player drew a frame (when camera and
 * content agree); paused, at once.
 */
const framing = ( p ) => p( `new Promise( ( resolve ) => {
	const measure = () => {
		const v = p.viewer, box = v.crbObject.currentBounds( v._bounds.clone() );
		const pts = [];
		for ( const x of [ box.min.x, box.max.x ] ) for ( const y of [ box.min.y, box.max.y ] ) for ( const z of [ box.min.z, box.max.z ] ) pts.push( v.camera.position.clone().set( x, y, z ).project( v.camera ) );
		const ext = ( k ) => Math.max( ...pts.map( ( q ) => q[ k ] ) ) - Math.min( ...pts.map( ( q ) => q[ k ] ) );
		const c = box.getCenter( v.camera.position.clone() ).project( v.camera );
		resolve( { size: Math.max( ext( 'x' ), ext( 'y' ) ), x: c.x, y: c.y } );
	};
	if ( p.playing ) p.addEventListener( 'frame', measure, { once: true } ); else measure();
} )` );

test( 'camera: frames the current frame (not the whole walk) on load, on "fit" and on double-click; framing="first" lets the walker leave the middle; follow keeps it centred', async ( { page } ) => {

	const errors = watchErrors( page );
	await packagePage( page );
	await page.evaluate( () => window.add( { src: '/data/walker.crb', controls: '' } ) );
	const p = player( page );
	await page.waitForFunction( () => document.querySelector( '#p' ).stats.complete && document.querySelector( '#p' ).currentFrame === 0 );
	// The walk spans about 20 box sizes: framing its whole box would leave the box at ~1/20.
	let f = await framing( p );
	expect( f.size, 'share of the view the walker fills on load' ).toBeGreaterThan( 0.6 );
	expect( Math.abs( f.x ) + Math.abs( f.y ) ).toBeLessThan( 0.1 );

	// Zoom out with the wheel, then double-click: framed again.
	await page.locator( '#p' ).hover();
	for ( let i = 0; i < 5; i ++ ) await page.mouse.wheel( 0, 400 );
	await page.waitForTimeout( 500 );
	expect( ( await framing( p ) ).size ).toBeLessThan( 0.5 );
	await page.locator( '#p >> #view' ).dblclick();
	await page.waitForTimeout( 300 );
	expect( ( await framing( p ) ).size ).toBeGreaterThan( 0.6 );

	// The walk is 13 times frame 0's box: the default ('auto') follows it.
	expect( await p( 'p.stats.framingUsed' ) ).toBe( 'follow' );
	// Framed on the first frame only, the walker leaves the middle; "Fit" brings it back.
	await p( 'p.framing = "first"' );
	await p( 'p.seek( 89 )' );
	f = await framing( p );
	expect( Math.abs( f.x ), 'the walker at the end, unfollowed' ).toBeGreaterThan( 0.5 );
	await page.locator( '#p >> #fit-button' ).click();
	await page.waitForTimeout( 300 );
	f = await framing( p );
	expect( Math.abs( f.x ) ).toBeLessThan( 0.1 );

	// With follow, playing from the start, it stays in the middle.
	await p( 'p.follow = true, p.seek( 0 )' );
	await page.locator( '#p >> #fit-button' ).click();
	await p( 'p.play()' );
	await page.waitForFunction( () => document.querySelector( '#p' ).currentFrame > 45 );
	f = await framing( p );
	expect( Math.abs( f.x ), 'followed walker, half way' ).toBeLessThan( 0.15 );
	errors.check();

} );

test( 'record: the button downloads one loop of the canvas as a WebM clip', async ( { page } ) => {

	test.setTimeout( 90_000 );
	const errors = watchErrors( page );
	await packagePage( page );
	await page.evaluate( () => window.add( { src: '/data/walker.crb', controls: '', loop: '', speed: '2' } ) );
	await page.waitForFunction( () => document.querySelector( '#p' ).stats.complete && document.querySelector( '#p' ).currentFrame === 0 );
	await expect( page.locator( '#p >> #record-button' ) ).toBeEnabled();
	const download = page.waitForEvent( 'download', { timeout: 60_000 } );
	await page.locator( '#p >> #record-button' ).click();
	await expect( page.locator( '#p >> #record-button' ) ).toHaveAttribute( 'aria-pressed', 'true' );
	const d = await download;
	expect( d.suggestedFilename() ).toBe( 'walker.webm' );
	const bytes = fs.readFileSync( await d.path() );
	expect( bytes.length ).toBeGreaterThan( 1000 );
	expect( bytes.subarray( 0, 4 ).toString( 'hex' ), 'EBML magic (WebM)' ).toBe( '1a45dfa3' );
	expect( bytes.includes( Buffer.from( 'webm' ) ) ).toBe( true );
	await expect( page.locator( '#p >> #record-button' ) ).toHaveAttribute( 'aria-pressed', 'false' );
	expect( await player( page )( 'p.playing' ), 'back to paused, as before' ).toBe( false );
	errors.check();

} );

test( 'properties set before the element is defined are kept (the upgrade replays them)', async ( { page } ) => {

	const errors = watchErrors( page );
	await page.goto( '/blank.html' );
	await page.evaluate( async () => {

		const p = document.createElement( 'crb-player' );
		p.id = 'p';
		p.src = '/data/points.crb';
		p.loop = true;
		p.color = 'un';
		document.body.append( p );
		await import( '/dist/crb-player.js' );

	} );
	await page.waitForFunction( () => document.querySelector( '#p' ).currentFrame >= 0 );
	expect( await player( page )( '[ p.getAttribute( "src" ), p.loop, p.viewer.loop, p.viewer.colorMode ]' ) ).toEqual( [ '/data/points.crb', true, true, 'un' ] );
	errors.check();

} );

test( 'smooth normals: the GPU path\'s per-frame normals (UN-bearing faces) equal a full recomputation; turned RB normals too', async ( { page } ) => {

	await page.goto( '/blank.html' );
	const r = await page.evaluate( async () => {

		const { CrbDecoder } = await import( '/src/crb-decoder.js' );
		const { CrbNormals } = await import( '/src/crb-normals.js' );
		await CrbDecoder.ready();
		const dec = CrbDecoder.fromBytes( new Uint8Array( await ( await fetch( '/data/demo.crb' ) ).arrayBuffer() ) );
		const h = dec.header, faces = dec.faces(), nodeRb = dec.nodeRb(), unNodes = dec.unNodes();
		const slot = new Float32Array( h.nodes );
		for ( let i = 0; i < h.nodes; i ++ ) slot[ i ] = nodeRb[ i ] === 0xffffffff ? - 1 : nodeRb[ i ];
		for ( let u = 0; u < unNodes.length; u ++ ) slot[ unNodes[ u ] ] = - ( u + 1 );
		const n = new CrbNormals( faces, dec.referencePositions(), slot );
		// Vertices all of whose faces lie in one RB: their turned reference normal is exact.
		const oneRb = new Int32Array( h.nodes ).fill( - 2 );
		for ( let f = 0; f < faces.length; f += 3 ) {

			const rbs = [ 0, 1, 2 ].map( ( k ) => slot[ faces[ f + k ] ] );
			const same = rbs[ 0 ] >= 0 && rbs.every( ( s ) => s === rbs[ 0 ] );
			for ( let k = 0; k < 3; k ++ ) {

				const v = faces[ f + k ];
				oneRb[ v ] = same && ( oneRb[ v ] === - 2 || oneRb[ v ] === rbs[ 0 ] ) ? rbs[ 0 ] : - 1;

			}

		}

		const rb = new Float32Array( h.rbCount * 12 ), un = new Float32Array( h.unCount * 3 );
		const pos = new Float32Array( h.nodes * 3 ), all = new Float32Array( h.nodes * 3 );
		const tex = new Float32Array( n.texFloats );
		let slotted = 0, turned = 0, worst = 0;
		for ( const f of [ 0, 37, h.frames - 1 ] ) {

			dec.rbTransformsInto( f, rb );
			dec.unPositionsInto( f, un );
			n.gpuFrame( rb, un, tex );
			n.cpuFrame( dec.frameInto( f, pos ), all );
			for ( let k = 0; k < n.vertices.length; k ++ ) {

				const v = n.vertices[ k ];
				worst = Math.max( worst, ...[ 0, 1, 2 ].map( ( c ) => Math.abs( tex[ k * 4 + c ] - all[ v * 3 + c ] ) ) );
				slotted ++;

			}

			for ( let v = 0; v < h.nodes; v ++ ) {

				const s = oneRb[ v ];
				if ( s < 0 || n.normSlot[ v ] >= 0 ) continue;
				const m = s * 12, ref = n.reference;
				for ( let c = 0; c < 3; c ++ ) {

					const t = rb[ m + c * 4 ] * ref[ v * 3 ] + rb[ m + c * 4 + 1 ] * ref[ v * 3 + 1 ] + rb[ m + c * 4 + 2 ] * ref[ v * 3 + 2 ];
					worst = Math.max( worst, Math.abs( t - all[ v * 3 + c ] ) );

				}

				turned ++;

			}

		}

		dec.dispose();
		return { slotted, turned, worst };

	} );
	expect( r.slotted, 'vertices with per-frame normals' ).toBeGreaterThan( 100 );
	expect( r.turned, 'rigid vertices checked' ).toBeGreaterThan( 100 );
	expect( r.worst ).toBeLessThan( 2e-3 );

} );

test( 'without WebGL: an error event of type "unsupported", and the message in the element', async ( { page } ) => {

	const pageErrors = [];
	page.on( 'pageerror', ( e ) => pageErrors.push( e.message ) );
	await page.addInitScript( () => {

		const getContext = HTMLCanvasElement.prototype.getContext;
		HTMLCanvasElement.prototype.getContext = function ( type, ...rest ) {

			return /webgl/.test( type ) ? null : getContext.call( this, type, ...rest );

		};

	} );
	await packagePage( page );
	await page.evaluate( () => window.add( { src: '/data/demo.crb' } ) );
	await page.waitForFunction( () => window.events.some( ( e ) => e.type === 'error' ) );
	const error = await page.evaluate( () => window.events.find( ( e ) => e.type === 'error' ).detail );
	expect( error.type ).toBe( 'unsupported' );
	expect( error.message ).toMatch( /^crb-player: WebGL is not available/ );
	await expect( page.locator( '#p >> #message' ) ).toHaveText( /cannot play/ );
	expect( pageErrors ).toEqual( [] );

} );

test( 'where a response body cannot be transferred (Safari), the worker downloads the file itself', async ( { page } ) => {

	const errors = watchErrors( page );
	await page.addInitScript( () => {

		const post = Worker.prototype.postMessage;
		window.__refused = 0;
		Worker.prototype.postMessage = function ( msg, transfer ) {

			if ( Array.isArray( transfer ) && transfer.some( ( t ) => t instanceof ReadableStream ) ) {

				window.__refused ++;
				throw new DOMException( 'ReadableStream could not be cloned.', 'DataCloneError' );

			}

			return post.call( this, msg, transfer );

		};

	} );
	const fetches = [];
	page.on( 'request', ( r ) => { if ( r.url().includes( '/data/demo.crb' ) ) fetches.push( r.url() ); } );
	await packagePage( page );
	await page.evaluate( () => window.add( { src: '/data/demo.crb', autoplay: '' } ) );
	await page.waitForFunction( () => document.querySelector( '#p' ).playing && document.querySelector( '#p' ).stats.complete );
	expect( await page.evaluate( () => window.__refused ) ).toBe( 1 );
	expect( fetches, 'the page\'s request, then the worker\'s' ).toHaveLength( 2 );
	expect( await player( page )( 'p.stats.framesReady' ) ).toBe( nativeFrames( DEFAULT_DIR, 'demo' ).frames );
	errors.check();

} );
