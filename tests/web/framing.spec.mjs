// The camera keeps what plays in view with the default framing ('auto'). Two scenes (see
// fixtures.mjs): the faller, a box that drops 6 units and slides 10.7 (its whole box 17.5
// times frame 0's: the camera follows it), and the hopper, a box that hops in place (its whole
// box 1.5 times frame 0's: the camera frames the whole hop and never moves). Each plays
// through once at the default settings; at every frame drawn, every decoded node is projected
// through the camera as it drew that frame and must land inside the canvas. With the old
// framing (frame 0's content, still) both fail: the faller drops out of the bottom of the view
// within a few frames, the hopper's top leaves it at the first hop.
import { test, expect } from '@playwright/test';
import { watchErrors, packagePage, player } from './helpers.mjs';

/**
 * In the page: `window.view( p, frame )` is the NDC range of the frame's decoded nodes through
 * the player's camera, and the camera, as drawn (called right after a frame is drawn).
 */
const installView = ( page ) => page.evaluate( () => {

	window.view = ( p, frame ) => {

		const v = p.viewer, cam = v.camera, pos = v.currentPositions();
		const q = cam.position.clone();
		const lo = [ Infinity, Infinity, Infinity ], hi = [ - Infinity, - Infinity, - Infinity ];
		for ( let i = 0; i < pos.length; i += 3 ) {

			q.set( pos[ i ], pos[ i + 1 ], pos[ i + 2 ] ).project( cam );
			for ( let k = 0; k < 3; k ++ ) {

				lo[ k ] = Math.min( lo[ k ], q.getComponent( k ) );
				hi[ k ] = Math.max( hi[ k ], q.getComponent( k ) );

			}

		}

		return { frame, lo, hi, camera: cam.position.toArray(), target: v.controls.target.toArray() };

	};

} );

/**
 * Plays the player `#p` from its first frame to the end; records the view at frame 0 and at
 * each `frame` event (fired right after the frame is drawn, while the camera is the one it was
 * drawn with). Resolves once the last frame is drawn.
 */
const playThrough = ( page ) => page.evaluate( () => new Promise( ( resolve ) => {

	const p = document.querySelector( '#p' );
	const track = [ window.view( p, p.currentFrame ) ];
	const onFrame = ( e ) => {

		track.push( window.view( p, e.detail.frame ) );
		if ( e.detail.frame === p.frames - 1 ) {

			p.removeEventListener( 'frame', onFrame );
			resolve( track );

		}

	};

	p.addEventListener( 'frame', onFrame );
	p.play();

} ) );

/** Paused, shows every frame from 0 to the last in turn; the view at each. */
const stepThrough = ( page ) => page.evaluate( async () => {

	const p = document.querySelector( '#p' );
	const track = [];
	for ( let f = 0; f < p.frames; f ++ ) {

		await p.seek( f );
		track.push( window.view( p, f ) );

	}

	return track;

} );

/** Every node of every recorded frame inside the canvas (NDC x, y in [−1, 1]) and the depth range. */
function expectInView( track ) {

	for ( const r of track ) {

		const where = `frame ${r.frame}: NDC x ${r.lo[ 0 ].toFixed( 3 )}…${r.hi[ 0 ].toFixed( 3 )}, y ${r.lo[ 1 ].toFixed( 3 )}…${r.hi[ 1 ].toFixed( 3 )}, z ${r.lo[ 2 ].toFixed( 4 )}…${r.hi[ 2 ].toFixed( 4 )}`;
		for ( let k = 0; k < 3; k ++ ) {

			expect( r.lo[ k ], where ).toBeGreaterThanOrEqual( - 1 );
			expect( r.hi[ k ], where ).toBeLessThanOrEqual( 1 );

		}

	}

}

async function open( page, src, attrs = {} ) {

	await packagePage( page );
	await page.evaluate( ( a ) => window.add( a ), { src, ...attrs } );
	await page.waitForFunction( () => document.querySelector( '#p' ).stats.complete && document.querySelector( '#p' ).currentFrame === 0 );
	await installView( page );

}

test( 'default framing, a box that falls and slides 20 of its sizes: followed, every node in view at every frame drawn and at every frame stepped through, and not shrunk to a speck', async ( { page } ) => {

	const errors = watchErrors( page );
	await open( page, '/data/faller.crb' );
	const p = player( page );
	const frames = await p( 'p.frames' );
	const played = await playThrough( page );
	// How many frames are drawn depends on the machine (SwiftShader: a third to all of them).
	expect( played.length, 'frames drawn over the play-through' ).toBeGreaterThanOrEqual( 20 );
	expect( played[ played.length - 1 ].frame ).toBe( frames - 1 );
	// The follow runs on the frames shown, in the file's time: frame by frame, paused, it
	// takes the same path as playing at full rate, and every frame is checked.
	const stepped = await stepThrough( page );
	expect( stepped.map( ( r ) => r.frame ) ).toEqual( [ ...Array( frames ).keys() ] );
	for ( const track of [ played, stepped ] ) {

		expectInView( track );
		// Following rather than backing off to the whole fall: framing the whole animation's
		// box would leave the box at about 1/17 of the view (an NDC extent near 0.07).
		for ( const r of track ) {

			const extent = Math.max( r.hi[ 0 ] - r.lo[ 0 ], r.hi[ 1 ] - r.lo[ 1 ] );
			expect( extent, `frame ${r.frame}: share of the view (2 = all) the box fills` ).toBeGreaterThan( 0.4 );

		}

	}

	expect( await p( 'p.stats.framing' ) ).toBe( 'auto' );
	expect( await p( 'p.stats.framingUsed' ) ).toBe( 'follow' );
	expect( await p( 'p.stats.follow' ) ).toBe( true );
	errors.check();

} );

test( 'default framing, a box that hops within 1.5 times its own box: the whole hop framed, the camera never moves, every node in view; ended is told', async ( { page } ) => {

	const errors = watchErrors( page );
	await open( page, '/data/hopper.crb' );
	const p = player( page );
	const track = await playThrough( page );
	expect( track.length ).toBeGreaterThanOrEqual( 20 );
	expectInView( track );
	for ( const r of track ) {

		expect( r.camera, `camera at frame ${r.frame}` ).toEqual( track[ 0 ].camera );
		expect( r.target, `target at frame ${r.frame}` ).toEqual( track[ 0 ].target );

	}

	expect( await p( 'p.stats.framingUsed' ) ).toBe( 'whole' );
	// Nothing changes on screen once the last frame is drawn: `ended` is still told.
	await page.waitForFunction( () => window.events.some( ( e ) => e.type === 'ended' ) );
	errors.check();

} );

test( 'framing attribute and the old follow: first leaves the faller behind; follow and framing="follow" follow the hopper; framing wins over follow; the user\'s orbit and zoom are kept', async ( { page } ) => {

	const errors = watchErrors( page );
	await open( page, '/data/faller.crb', { framing: 'first', controls: '' } );
	const p = player( page );
	expect( await p( 'p.stats.framingUsed' ) ).toBe( 'first' );
	await expect( page.locator( '#p >> #framing' ) ).toHaveValue( 'first' );
	await p( 'p.seek( 60 )' );
	const centre = () => p( `( () => {
		const v = p.viewer, box = v.crbObject.currentBounds( v._bounds.clone() );
		return box.getCenter( v.camera.position.clone() ).project( v.camera ).toArray();
	} )()` );
	expect( Math.max( ...( await centre() ).slice( 0, 2 ).map( Math.abs ) ), 'frame 0 framed, still: the box fell out of it' ).toBeGreaterThan( 1 );

	// Follow, paused: a seek cuts to the content; the user's view direction and zoom stay.
	await p( 'p.framing = "follow"' );
	expect( await p( 'p.stats.framingUsed' ) ).toBe( 'follow' );
	await expect( page.locator( '#p >> #framing' ) ).toHaveValue( 'follow' );
	const turned = await p( `( () => {
		const v = p.viewer, offset = v.camera.position.clone().sub( v.controls.target );
		const fit = offset.length();
		offset.set( - 0.6, 0.5, 0.62 ).setLength( 2 * fit ); // as if orbited and zoomed out 2×
		v.camera.position.copy( v.controls.target ).add( offset );
		return { dir: offset.clone().normalize().toArray(), fit };
	} )()` );
	await p( 'p.seek( 100 )' );
	await page.evaluate( () => new Promise( ( r ) => requestAnimationFrame( () => requestAnimationFrame( r ) ) ) );
	const after = await p( `( () => {
		const v = p.viewer, offset = v.camera.position.clone().sub( v.controls.target );
		return { dir: offset.clone().normalize().toArray(), dist: offset.length() };
	} )()` );
	after.dir.forEach( ( c, k ) => expect( c, 'view direction kept' ).toBeCloseTo( turned.dir[ k ], 6 ) );
	expect( after.dist / turned.fit, 'the user\'s zoom kept' ).toBeGreaterThan( 1.5 );
	const c = await centre();
	expect( Math.abs( c[ 0 ] ) + Math.abs( c[ 1 ] ), 'followed to frame 100' ).toBeLessThan( 0.05 );

	// The old attribute: follow is framing="follow" unless a framing attribute says otherwise.
	await p( 'p.src = "/data/hopper.crb", p.removeAttribute( "framing" ), p.setAttribute( "follow", "" )' );
	await page.waitForFunction( () => document.querySelector( '#p' ).stats.fileName === 'hopper.crb' && document.querySelector( '#p' ).currentFrame === 0 );
	expect( await p( '[ p.framing, p.follow, p.stats.framingUsed ]' ) ).toEqual( [ 'follow', true, 'follow' ] );
	await p( 'p.setAttribute( "framing", "whole" )' );
	expect( await p( '[ p.framing, p.follow, p.stats.framingUsed ]' ) ).toEqual( [ 'whole', false, 'whole' ] );
	await p( 'p.follow = true' );
	expect( await p( '[ p.getAttribute( "framing" ), p.stats.framingUsed ]' ) ).toEqual( [ 'follow', 'follow' ] );
	await p( 'p.follow = false' );
	expect( await p( '[ p.hasAttribute( "framing" ), p.hasAttribute( "follow" ), p.framing, p.stats.framingUsed ]' ) ).toEqual( [ false, false, 'auto', 'whole' ] );
	errors.check();

} );
