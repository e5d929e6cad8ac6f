// Test and benchmark files for the web viewer, made by the workspace's own encoder:
// `cargo run --release -p crb-encoder --example web_fixtures` encodes the demo scene and a
// point scene (and, for the benchmark, a larger one) and writes each file's native decode
// (frames × nodes × 3 f32) beside it, for the bit-exact comparison with the browser.
// Damaged copies are cut and flipped here.
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

export const ROOT = path.resolve( path.dirname( fileURLToPath( import.meta.url ) ), '../..' );
export const DEFAULT_DIR = path.join( ROOT, 'target', 'web-fixtures' );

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

	const have = fs.existsSync( path.join( dir, 'fixtures.json' ) ) && ( ! bench || fs.existsSync( path.join( dir, 'bench.crb' ) ) );
	if ( ! ( reuse && have ) ) {

		const args = [ 'run', '--release', '--quiet', '-p', 'crb-encoder', '--example', 'web_fixtures', '--', dir ];
		if ( bench ) args.push( '--bench' );
		execFileSync( 'cargo', args, { cwd: ROOT, stdio: [ 'ignore', 'inherit', 'inherit' ] } );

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

/** The native decode of `name` as a Float32Array (frames × nodes × 3). */
export function nativeFrames( dir, name ) {

	const buf = fs.readFileSync( path.join( dir, `${name}.native.f32` ) );
	return new Float32Array( buf.buffer, buf.byteOffset, buf.byteLength / 4 );

}

/** fixtures.json: per file {nodes, frames, rbs, crbs, uns, bytes, blockFrames}. */
export function fixtureInfo( dir ) {

	return JSON.parse( fs.readFileSync( path.join( dir, 'fixtures.json' ), 'utf8' ) );

}
