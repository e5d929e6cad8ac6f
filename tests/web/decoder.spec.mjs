// The WebAssembly decoder module (web-viewer/src/crb-decoder.js) on its own, in the page:
// bit-identical frames to the native decoder, the same result however a stream is split,
// every prefix of a file refused with a decoder error (never a trap or an exception of
// another kind), trailing bytes refused, and the GPU-path data (RB transforms + UN positions)
// rebuilding exactly the frames that frameInto gives; the warm-up decodes its built-in file.
import { test, expect } from '@playwright/test';
import fs from 'node:fs';
import path from 'node:path';
import { DEFAULT_DIR, nativeFrames } from './fixtures.mjs';
import { watchErrors } from './helpers.mjs';

/** FNV-1a over each frame's bytes: a short fingerprint to compare across the page boundary. */
function frameHashes( data, nodes, frames ) {

	const out = [];
	const u8 = new Uint8Array( data.buffer, data.byteOffset, data.byteLength );
	const n = nodes * 12;
	for ( let f = 0; f < frames; f ++ ) {

		let h = 0x811c9dc5;
		for ( let i = f * n; i < ( f + 1 ) * n; i ++ ) h = Math.imul( h ^ u8[ i ], 0x01000193 ) >>> 0;
		out.push( h );

	}

	return out;

}

async function openDecoderPage( page ) {

	await page.goto( '/blank.html' );
	await page.evaluate( async () => {

		const { CrbDecoder } = await import( '/src/crb-decoder.js' );
		await CrbDecoder.ready();
		window.CrbDecoder = CrbDecoder;

	} );
	await page.evaluate( ( src ) => {

		window.frameHashes = eval( '(' + src + ')' );

	}, frameHashes.toString() );

}

for ( const name of [ 'demo', 'points' ] ) {

	test( `frameInto is bit-identical to the native decoder, every frame (${name})`, async ( { page } ) => {

		const errors = watchErrors( page );
		await openDecoderPage( page );
		const nat = nativeFrames( DEFAULT_DIR, name );
		const want = frameHashes( nat.data, nat.nodes, nat.frames );
		const got = await page.evaluate( async ( file ) => {

			const bytes = new Uint8Array( await ( await fetch( file ) ).arrayBuffer() );
			const dec = window.CrbDecoder.fromBytes( bytes );
			const { frames, nodes } = dec.header;
			const all = new Float32Array( frames * nodes * 3 );
			for ( let f = 0; f < frames; f ++ ) dec.frameInto( f, all.subarray( f * nodes * 3, ( f + 1 ) * nodes * 3 ) );
			dec.dispose();
			return { frames, nodes, hashes: window.frameHashes( all, nodes, frames ) };

		}, `/data/${name}.crb` );
		expect( got.frames ).toBe( nat.frames );
		expect( got.nodes ).toBe( nat.nodes );
		expect( got.hashes ).toEqual( want );
		errors.check();

	} );

}

test( 'the same frames however the stream is split', async ( { page } ) => {

	await openDecoderPage( page );
	const result = await page.evaluate( async () => {

		const bytes = new Uint8Array( await ( await fetch( '/data/demo.crb' ) ).arrayBuffer() );
		const whole = window.CrbDecoder.fromBytes( bytes );
		const { frames, nodes } = whole.header;
		const frame = ( dec, f ) => dec.frameInto( f, new Float32Array( nodes * 3 ) );
		const reference = [ 0, 17, 63, frames - 1 ].map( ( f ) => window.frameHashes( frame( whole, f ), nodes, 1 )[ 0 ] );
		let seed = 12345;
		const rand = () => ( seed = ( Math.imul( seed, 1103515245 ) + 12345 ) >>> 0 ) / 2 ** 32;
		const failures = [];
		for ( const maxChunk of [ 1, 7, 100, 4096, 65536 ] ) {

			const dec = window.CrbDecoder.stream();
			let readyBefore = 0;
			for ( let at = 0; at < bytes.length; ) {

				const n = maxChunk === 1 ? 1 : 1 + Math.floor( rand() * maxChunk );
				dec.push( bytes.subarray( at, at + n ) );
				at += n;
				if ( dec.framesReady < readyBefore ) failures.push( `framesReady went back (${maxChunk})` );
				readyBefore = dec.framesReady;

			}

			dec.finish();
			const got = [ 0, 17, 63, frames - 1 ].map( ( f ) => window.frameHashes( frame( dec, f ), nodes, 1 )[ 0 ] );
			if ( JSON.stringify( got ) !== JSON.stringify( reference ) ) failures.push( `chunks up to ${maxChunk}: ${got} vs ${reference}` );
			dec.dispose();

		}

		return failures;

	} );
	expect( result ).toEqual( [] );

} );

test( 'every prefix of a file is refused with a decoder error; so is a trailing byte', async ( { page } ) => {

	const errors = watchErrors( page );
	await openDecoderPage( page );
	const result = await page.evaluate( async () => {

		const bytes = new Uint8Array( await ( await fetch( '/data/points.crb' ) ).arrayBuffer() );
		const bad = [];
		const cuts = [];
		for ( let n = 0; n < Math.min( 400, bytes.length ); n ++ ) cuts.push( n );
		// Every cut in the first 400 bytes (preamble, header, tables), then 300 spread evenly.
		const step = Math.max( 1, Math.floor( ( bytes.length - 400 ) / 300 ) );
		for ( let n = 400; n < bytes.length; n += step ) cuts.push( n );
		cuts.push( bytes.length - 1 );
		for ( const n of cuts ) {

			for ( const how of [ 'fromBytes', 'stream' ] ) {

				try {

					if ( how === 'fromBytes' ) window.CrbDecoder.fromBytes( bytes.subarray( 0, n ) ).dispose();
					else window.CrbDecoder.stream().push( bytes.subarray( 0, n ) ).finish().dispose();
					bad.push( `${how} accepted a prefix of ${n} bytes` );

				} catch ( e ) {

					if ( ! ( e instanceof Error ) || ! /^crb-decoder: (truncated file|not a \.crb)/.test( e.message ) ) bad.push( `${how}, ${n} bytes: ${e && e.message}` );

				}

			}

		}

		const longer = new Uint8Array( bytes.length + 1 );
		longer.set( bytes );
		let trailing = null;
		try {

			window.CrbDecoder.fromBytes( longer );

		} catch ( e ) {

			trailing = e.message;

		}

		return { bad, tested: cuts.length, trailing };

	} );
	expect( result.bad ).toEqual( [] );
	expect( result.tested ).toBeGreaterThan( 500 );
	expect( result.trailing ).toMatch( /^crb-decoder: trailing bytes/ );
	errors.check();

} );

test( 'RB transforms + UN positions (the GPU path\'s data) rebuild frameInto exactly', async ( { page } ) => {

	await openDecoderPage( page );
	const result = await page.evaluate( async () => {

		const bytes = new Uint8Array( await ( await fetch( '/data/demo.crb' ) ).arrayBuffer() );
		const dec = window.CrbDecoder.fromBytes( bytes );
		const h = dec.header;
		const ref = dec.referencePositions();
		const nodeRb = dec.nodeRb();
		const unNodes = dec.unNodes();
		const rb = new Float32Array( h.rbCount * 12 );
		const un = new Float32Array( h.unCount * 3 );
		const want = new Float32Array( h.nodes * 3 );
		const crb = new Uint32Array( h.rbCount );
		const fr = Math.fround;
		const out = { mismatches: 0, badCrb: 0, liveCounts: [] };
		for ( let f = 0; f < h.frames; f += 7 ) {

			dec.frameInto( f, want );
			dec.rbTransformsInto( f, rb );
			dec.unPositionsInto( f, un );
			const live = dec.rbCrbInto( f, crb );
			out.liveCounts.push( live );
			for ( let i = 0; i < h.rbCount; i ++ ) if ( crb[ i ] >= h.crbCount ) out.badCrb ++;
			for ( let i = 0; i < h.nodes; i ++ ) {

				const r = nodeRb[ i ];
				if ( r === 0xffffffff ) continue;
				for ( let k = 0; k < 3; k ++ ) {

					const m = r * 12 + k * 4;
					const x = ref[ i * 3 ], y = ref[ i * 3 + 1 ], z = ref[ i * 3 + 2 ];
					const v = fr( fr( fr( fr( rb[ m ] * x ) + fr( rb[ m + 1 ] * y ) ) + fr( rb[ m + 2 ] * z ) ) + rb[ m + 3 ] );
					if ( v !== want[ i * 3 + k ] ) out.mismatches ++;

				}

			}

			for ( let u = 0; u < unNodes.length; u ++ ) {

				for ( let k = 0; k < 3; k ++ ) if ( un[ u * 3 + k ] !== want[ unNodes[ u ] * 3 + k ] ) out.mismatches ++;

			}

		}

		// Size checks: a short output buffer is a decoder error, not a crash.
		try {

			dec.frameInto( 0, new Float32Array( 3 ) );

		} catch ( e ) {

			out.shortBuffer = e.message;

		}

		try {

			dec.frameInto( h.frames, want );

		} catch ( e ) {

			out.pastEnd = e.message;

		}

		dec.dispose();
		return out;

	} );
	expect( result.mismatches ).toBe( 0 );
	expect( result.badCrb ).toBe( 0 );
	expect( Math.max( ...result.liveCounts ) ).toBeGreaterThan( 1 );
	expect( result.shortBuffer ).toMatch( /^crb-decoder: frameInto needs an output array/ );
	expect( result.pastEnd ).toMatch( /^crb-decoder: bad request: frame \d+ is not available/ );

} );

test( 'the format test vectors decode in the browser to their golden CRC-32s (format-spec/vectors)', async ( { page } ) => {

	const dir = path.join( path.dirname( DEFAULT_DIR ), '..', 'format-spec', 'vectors' );
	const sums = fs.readFileSync( path.join( dir, 'checksums.txt' ), 'utf8' ).trim().split( '\n' ).map( ( l ) => l.split( ': ' ) );
	expect( sums.length ).toBeGreaterThan( 0 );
	await openDecoderPage( page );
	for ( const [ name, crc ] of sums ) {

		const got = await page.evaluate( ( b64 ) => {

			const bytes = Uint8Array.from( atob( b64 ), ( c ) => c.charCodeAt( 0 ) );
			const dec = window.CrbDecoder.fromBytes( bytes );
			const { frames, nodes } = dec.header;
			const table = new Uint32Array( 256 ).map( ( _, n ) => {

				let c = n;
				for ( let k = 0; k < 8; k ++ ) c = c & 1 ? 0xedb88320 ^ ( c >>> 1 ) : c >>> 1;
				return c;

			} );
			let c = 0xffffffff;
			const frame = new Float32Array( nodes * 3 );
			for ( let f = 0; f < frames; f ++ ) {

				const u8 = new Uint8Array( dec.frameInto( f, frame ).buffer );
				for ( let i = 0; i < u8.length; i ++ ) c = table[ ( c ^ u8[ i ] ) & 0xff ] ^ ( c >>> 8 );

			}

			dec.dispose();
			return ( ( c ^ 0xffffffff ) >>> 0 ).toString( 16 ).padStart( 8, '0' );

		}, fs.readFileSync( path.join( dir, name ) ).toString( 'base64' ) );
		expect( got, name ).toBe( crc );

	}

} );

test( 'CrbDecoder.warmUp decodes its built-in file (the demo_small vector) and leaves the decoder usable', async ( { page } ) => {

	const errors = watchErrors( page );
	await openDecoderPage( page );
	const vector = fs.readFileSync( path.join( path.dirname( DEFAULT_DIR ), '..', 'format-spec', 'vectors', 'demo_small.crb' ) );
	const got = await page.evaluate( async ( b64 ) => {

		const { default: builtIn } = await import( '/pkg/crb_warmup.js' );
		const ms = window.CrbDecoder.warmUp( 3 );
		const dec = window.CrbDecoder.fromBytes( Uint8Array.from( atob( b64 ), ( c ) => c.charCodeAt( 0 ) ) );
		const frames = dec.header.frames;
		dec.dispose();
		return { ms, frames, builtIn: Array.from( builtIn ) };

	}, vector.toString( 'base64' ) );
	expect( got.builtIn ).toEqual( Array.from( vector ) );
	expect( got.ms ).toBeGreaterThan( 0 );
	expect( got.frames ).toBeGreaterThan( 0 );
	errors.check();

} );
