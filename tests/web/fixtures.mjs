// Test and benchmark files for the web viewer, made by the workspace's own `crb` CLI:
// `crb demo` (the demo scene: rigid boxes, a waving mesh sheet, particles), and `crb encode`
// of point scenes generated here as .npy (rigid clusters + free particles; a larger one for
// the benchmark). `crb decode` writes each file's native decode, for the bit-exact comparison
// with the browser. Damaged copies are cut and flipped here.
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

export const ROOT = path.resolve( path.dirname( fileURLToPath( import.meta.url ) ), '../..' );
export const DEFAULT_DIR = path.join( ROOT, 'target', 'web-fixtures' );
const CRB = path.join( ROOT, 'target', 'release', 'crb' );

/** Writes a C-order float32 .npy of `shape` (NumPy format 1.0). */
export function writeNpy( file, data, shape ) {

	let header = `{'descr': '<f4', 'fortran_order': False, 'shape': (${shape.join( ', ' )}${shape.length === 1 ? ',' : ''}), }`;
	const total = 10 + header.length + 1;
	header += ' '.repeat( ( 64 - ( total % 64 ) ) % 64 ) + '\n';
	const pre = Buffer.alloc( 10 );
	Buffer.from( [ 0x93 ] ).copy( pre, 0 );
	pre.write( 'NUMPY', 1, 'latin1' );
	pre[ 6 ] = 1; pre[ 7 ] = 0;
	pre.writeUInt16LE( header.length, 8 );
	fs.writeFileSync( file, Buffer.concat( [ pre, Buffer.from( header, 'latin1' ), Buffer.from( data.buffer, data.byteOffset, data.byteLength ) ] ) );

}

/** Reads a little-endian float32 .npy: {shape, data}. */
export function readNpy( file ) {

	const buf = fs.readFileSync( file );
	if ( buf[ 0 ] !== 0x93 || buf.toString( 'latin1', 1, 6 ) !== 'NUMPY' ) throw new Error( `${file}: not a .npy` );
	const major = buf[ 6 ];
	const len = major === 1 ? buf.readUInt16LE( 8 ) : buf.readUInt32LE( 8 );
	const start = ( major === 1 ? 10 : 12 ) + len;
	const header = buf.toString( 'latin1', major === 1 ? 10 : 12, start );
	if ( ! header.includes( "'<f4'" ) ) throw new Error( `${file}: expected float32, header ${header}` );
	const shape = header.match( /'shape': \(([^)]*)\)/ )[ 1 ].split( ',' ).filter( ( v ) => v.trim() ).map( Number );
	const bytes = buf.subarray( start );
	const data = new Float32Array( bytes.buffer.slice( bytes.byteOffset, bytes.byteOffset + bytes.byteLength ) );
	return { shape, data };

}

/**
 * A point scene: `clusters` rigid boxes of `perEdge`² points per face, spinning (`turn` times
 * as fast; 0: never) and bobbing (`bob` units up and down) on a grid, plus `particles` free
 * particles on their own circles; everything drifts along x at `drift` units per second (a
 * walker: small content, a long way) and is moved by `path( t )` ([x, y, z] at t seconds, if
 * given). Deterministic.
 */
export function pointScene( { clusters, perEdge, frames, particles, seed, drift = 0, turn = 1, bob: bobHeight = 0.3, path = null } ) {

	let state = seed >>> 0;
	const rand = () => {

		state = ( Math.imul( state, 1664525 ) + 1013904223 ) >>> 0;
		return state / 4294967296;

	};

	const side = Math.ceil( Math.sqrt( clusters ) );
	const bodies = [];
	for ( let c = 0; c < clusters; c ++ ) {

		const half = [ 0.2 + 0.1 * rand(), 0.15 + 0.1 * rand(), 0.2 ];
		const pts = [];
		for ( let axis = 0; axis < 3; axis ++ ) for ( const s of [ - 1, 1 ] ) for ( let a = 0; a < perEdge; a ++ ) for ( let b = 0; b < perEdge; b ++ ) {

			const p = [ 0, 0, 0 ];
			p[ axis ] = s;
			p[ ( axis + 1 ) % 3 ] = a / ( perEdge - 1 ) * 2 - 1;
			p[ ( axis + 2 ) % 3 ] = b / ( perEdge - 1 ) * 2 - 1;
			pts.push( [ p[ 0 ] * half[ 0 ], p[ 1 ] * half[ 1 ], p[ 2 ] * half[ 2 ] ] );

		}

		bodies.push( { pts, home: [ ( c % side ) - side / 2, 0, Math.floor( c / side ) - side / 2 ], spin: 0.5 + 2 * rand(), phase: 6 * rand() } );

	}

	const seeds = Array.from( { length: particles }, () => [ rand() - 0.5, rand(), rand() - 0.5 ] );
	const nodes = bodies.reduce( ( n, b ) => n + b.pts.length, 0 ) + particles;
	const data = new Float32Array( frames * nodes * 3 );
	let o = 0;
	for ( let f = 0; f < frames; f ++ ) {

		const t = f / 30;
		const [ px, py, pz ] = path ? path( t ) : [ 0, 0, 0 ];
		for ( const b of bodies ) {

			const ay = turn * b.spin * t, ax = turn * 0.5 * t;
			const [ cy, sy, cx, sx ] = [ Math.cos( ay ), Math.sin( ay ), Math.cos( ax ), Math.sin( ax ) ];
			const bob = bobHeight * Math.sin( 2 * t + b.phase );
			for ( const [ x, y, z ] of b.pts ) {

				// Rotate about x, then about y.
				const y1 = cx * y - sx * z, z1 = sx * y + cx * z;
				data[ o ++ ] = cy * x + sy * z1 + b.home[ 0 ] + drift * t + px;
				data[ o ++ ] = y1 + bob + py;
				data[ o ++ ] = - sy * x + cy * z1 + b.home[ 2 ] + pz;

			}

		}

		for ( let k = 0; k < particles; k ++ ) {

			const s = seeds[ k ];
			const a = t * ( 1 + ( k % 3 ) ) + s[ 0 ] * 9;
			data[ o ++ ] = s[ 0 ] * 3 + 0.3 * Math.cos( a ) + drift * t + px;
			data[ o ++ ] = 1 + s[ 1 ] + 0.3 * Math.sin( a ) + py;
			data[ o ++ ] = s[ 2 ] * 3 + pz;

		}

	}

	return { data, shape: [ frames, nodes, 3 ] };

}

/**
 * The faller's path: dropped from 6 units (g = 9.8), it lands after 1.1 s at 10.8 units/s and
 * slides along x from 8 units/s, slowing at 3 units/s², to a stop 10.7 units on at 3.8 s.
 */
export function fallAndSlide( t ) {

	const g = 9.8, h = 6, land = Math.sqrt( 2 * h / g ), v0 = 8, a = 3;
	if ( t < land ) return [ 0, h - g * t * t / 2, 0 ];
	const s = Math.min( t - land, v0 / a );
	return [ v0 * s - a * s * s / 2, 0, 0 ];

}

/** The hopper's path: hops 0.5 units up, once a second. */
export const hop = ( t ) => [ 0, 0.5 * Math.abs( Math.sin( Math.PI * t ) ), 0 ];

function crb( ...args ) {

	execFileSync( CRB, args, { cwd: ROOT, stdio: [ 'ignore', 'ignore', 'inherit' ] } );

}

/** Offsets of the sections of a .crb: [{tag, start, end}] (SPEC §3 framing). */
export function sections( bytes ) {

	const out = [];
	let at = 12;
	while ( at + 8 <= bytes.length ) {

		const len = bytes.readUInt32LE( at );
		const tag = bytes.subarray( at + 4, at + 8 ).toString( 'latin1' );
		out.push( { tag, start: at, end: at + 12 + len } );
		at += 12 + len;

	}

	return out;

}

/**
 * Makes the fixtures in `dir` (default target/web-fixtures) unless `reuse` and they exist.
 * Returns the directory.
 */
export async function ensureFixtures( { bench = false, dir = DEFAULT_DIR, reuse = true } = {} ) {

	const names = [ 'demo', 'points' ];
	const have = names.every( ( n ) => fs.existsSync( path.join( dir, `native-${n}`, 'frames.npy' ) ) )
		&& [ 'walker', 'faller', 'hopper' ].every( ( n ) => fs.existsSync( path.join( dir, `${n}.crb` ) ) )
		&& ( ! bench || fs.existsSync( path.join( dir, 'bench200k.crb' ) ) );
	if ( ! ( reuse && have ) ) {

		execFileSync( 'cargo', [ 'build', '--release', '--locked', '--quiet', '-p', 'crb-cli', '--bin', 'crb' ], { cwd: ROOT, stdio: [ 'ignore', 'inherit', 'inherit' ] } );
		fs.mkdirSync( dir, { recursive: true } );
		crb( 'demo', '-o', path.join( dir, 'demo.crb' ), '--eps', '0.01' );
		const scenes = {
			points: { clusters: 12, perEdge: 8, frames: 90, particles: 300, seed: 11 },
			// One box walking 9 units (about 20 of its sizes) in 3 s: the camera test's scene.
			walker: { clusters: 1, perEdge: 8, frames: 90, particles: 0, seed: 3, drift: 3 },
			// The framing test's: one box that falls 6 units and slides 10.7 (about 20 of its
			// sizes, spinning as it goes), and one that hops in place without turning (the whole
			// hop's box about 1.5 times the box's diagonal).
			faller: { clusters: 1, perEdge: 8, frames: 120, particles: 0, seed: 5, path: fallAndSlide },
			hopper: { clusters: 1, perEdge: 8, frames: 90, particles: 0, seed: 3, turn: 0, bob: 0, path: hop },
		};
		if ( bench ) {

			scenes.bench = { clusters: 200, perEdge: 10, frames: 120, particles: 2000, seed: 5 };
			// 130 boxes of 1536 points + 320 particles: 200,000 nodes (the frame-rate benchmark).
			scenes.bench200k = { clusters: 130, perEdge: 16, frames: 60, particles: 320, seed: 7 };

		}

		for ( const [ name, params ] of Object.entries( scenes ) ) {

			const { data, shape } = pointScene( params );
			// A folder of its own: the encoder picks up faces.npy / colors.npy beside its input.
			const src = path.join( dir, `src-${name}` );
			fs.mkdirSync( src, { recursive: true } );
			const npy = path.join( src, `${name}.npy` );
			writeNpy( npy, data, shape );
			crb( 'encode', npy, '-o', path.join( dir, `${name}.crb` ), '--eps', '0.01' );
			fs.rmSync( src, { recursive: true } );

		}

		// (The benchmark file is not decoded natively: 176 MB of .npy for nothing.)
		// Each into a folder of its own, as the decoder writes faces.npy / colors.npy beside it.
		for ( const name of names ) {

			fs.mkdirSync( path.join( dir, `native-${name}` ), { recursive: true } );
			crb( 'decode', path.join( dir, `${name}.crb` ), '-o', path.join( dir, `native-${name}`, 'frames.npy' ) );

		}

	}

	const demo = fs.readFileSync( path.join( dir, 'demo.crb' ) );
	const secs = sections( demo );
	const fram = secs.filter( ( s ) => s.tag === 'FRAM' );
	const head = secs.find( ( s ) => s.tag === 'HEAD' );
	// Cut in the middle of the third frame block: the first blocks play, then the stream ends.
	const cut = fram.length > 2 ? Math.floor( ( fram[ 2 ].start + fram[ 2 ].end ) / 2 ) : Math.floor( demo.length / 2 );
	fs.writeFileSync( path.join( dir, 'truncated.crb' ), demo.subarray( 0, cut ) );
	fs.writeFileSync( path.join( dir, 'truncated-early.crb' ), demo.subarray( 0, 40 ) );
	// A flipped byte inside the second frame block's payload: its CRC-32 no longer matches.
	const bad = Buffer.from( demo );
	const target = fram.length > 1 ? fram[ 1 ] : secs[ secs.length - 2 ];
	bad[ Math.floor( ( target.start + 8 + target.end - 4 ) / 2 ) ] ^= 0x5a;
	fs.writeFileSync( path.join( dir, 'corrupt.crb' ), bad );
	// A flipped byte in the header: nothing can be shown.
	const badHead = Buffer.from( demo );
	badHead[ head.start + 10 ] ^= 0xff;
	fs.writeFileSync( path.join( dir, 'corrupt-header.crb' ), badHead );
	fs.writeFileSync( path.join( dir, 'not-crb.crb' ), Buffer.from( 'this is a text file, not a .crb\n'.repeat( 20 ) ) );
	return dir;

}

/** The native decode (`crb decode`) of `name`: {frames, nodes, data} (frames × nodes × 3). */
export function nativeFrames( dir, name ) {

	const { shape, data } = readNpy( path.join( dir, `native-${name}`, 'frames.npy' ) );
	return { frames: shape[ 0 ], nodes: shape[ 1 ], data };

}
