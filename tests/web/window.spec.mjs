// <crb-player> playing a file decoded on demand: `frame-memory` below what its positions take,
// so the worker keeps the compressed blocks and holds only a window of decoded frames. Every
// frame shown, after seeks back and forth and through the loop, is bit-identical to the native
// decode, and the worker never holds more frames than its window (the counter it reports).
import { test, expect } from '@playwright/test';
import { DEFAULT_DIR, nativeFrames } from './fixtures.mjs';
import { watchErrors, packagePage, player, pagePositions, nativeFrame, firstMismatch } from './helpers.mjs';

for ( const path of [ 'gpu', 'cpu' ] ) {

	test( `a file longer than the window: seeks back and forth and the loop show the native frames; at most the window is held (${path} path)`, async ( { page } ) => {

		const errors = watchErrors( page );
		const nat = nativeFrames( DEFAULT_DIR, 'points' );
		await packagePage( page );
		const attrs = { src: '/data/points.crb', 'frame-memory': '0', speed: '6', loop: '' };
		if ( path === 'cpu' ) attrs.path = 'cpu';
		await page.evaluate( ( a ) => window.add( a ), attrs );
		const p = player( page );
		await page.waitForFunction( () => {

			const s = document.querySelector( '#p' ).stats;
			return s.complete && s.frame >= 0;

		}, null, { timeout: 30_000 } );
		const windowFrames = await p( "p.stats.windowFrames" );
		expect( windowFrames, 'a window shorter than the file' ).toBeGreaterThan( 0 );
		expect( windowFrames ).toBeLessThan( nat.frames );

		const shows = async ( f, why ) => {

			expect( firstMismatch( await pagePositions( page, '#p' ), nativeFrame( nat, f ) ), `frame ${f} (${why}): first differing float` ).toBe( - 1 );
			const held = await p( 'p.stats.heldFrames' );
			expect( f >= held.from && f < held.to, `frame ${f} is held (${held.from}..${held.to})` ).toBe( true );
			expect( held.to - held.from ).toBeLessThanOrEqual( windowFrames );

		};

		// Forwards past the window, back to the start, and jumps both ways.
		for ( const f of [ nat.frames - 1, 0, 60, 5, 44, 43, 88, 17 ] ) {

			await p( `p.seek( ${f} )` );
			await shows( f, 'seek' );

		}

		// Playing through the end and round the loop twice.
		await p( 'p.seek( 70 ), p.play()' );
		await page.waitForFunction( () => window.events.filter( ( e ) => e.type === 'frame' ).map( ( e ) => e.detail.frame ).filter( ( f, i, a ) => i > 0 && f < a[ i - 1 ] ).length >= 2, null, { timeout: 60_000 } );
		await p( 'p.pause()' );
		const f = await p( 'p.currentFrame' );
		await shows( f, 'played' );
		const stats = await p( 'p.stats' );
		expect( stats.heldMax, 'never more than the window held' ).toBeLessThanOrEqual( windowFrames );
		expect( stats.heldMax, 'decoded ahead of the play head' ).toBeGreaterThan( 1 );
		errors.check();

	} );

}

test( 'a file whose positions fit the frame memory (the default) keeps every frame: no window', async ( { page } ) => {

	const errors = watchErrors( page );
	await packagePage( page );
	await page.evaluate( () => window.add( { src: '/data/points.crb' } ) );
	await page.waitForFunction( () => document.querySelector( '#p' ).stats.complete, null, { timeout: 30_000 } );
	expect( await player( page )( '[ p.frameMemory, p.stats.windowFrames, p.stats.heldMax ]' ) ).toEqual( [ 64, null, 0 ] );
	errors.check();

} );
