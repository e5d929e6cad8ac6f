/**
 * crb-decoder.js: the WebAssembly `.crb` decoder as a small ES module.
 *
 * Wraps the wasm-bindgen output in `../pkg/` (built by `web-viewer/build-wasm.sh`, not
 * committed). Works in a window or a (module) Worker; the viewer runs it in a Worker.
 *
 *     import { CrbDecoder } from './crb-decoder.js';
 *     await CrbDecoder.ready();                    // fetch + compile the .wasm once
 *     const dec = CrbDecoder.stream();             // or CrbDecoder.fromBytes(u8)
 *     for await (const chunk of stream) { dec.push(chunk); if (dec.framesReady) ... }
 *     dec.finish();                                // throws 'crb-decoder: truncated file: …'
 *     const out = new Float32Array(dec.header.nodes * 3);
 *     dec.frameInto(7, out);                       // bit-identical to the native decoder
 *     dec.dispose();
 *
 * Trust: safe for untrusted input. A malformed, corrupt or truncated file makes the call throw
 * an `Error` whose message starts with `crb-decoder: ` followed by the decoder's lower-case
 * reason, and whose `kind` says which it is, as data (`CrbDecoderErrorKind`, from the Rust
 * `ErrorKind`); it never reads out of bounds. A handle that threw in `push`/`finish` stays failed.
 *
 * Size constraints: `out` buffers must hold at least nodes×3 (frameInto), rbCount×12
 * (rbTransformsInto), unCount×3 (unPositionsInto) or rbCount (rbCrbInto) elements.
 * Memory: the decoder charges every table to a budget, 2 GiB unless `maxMemoryBytes` is given.
 * With `frameMemoryBytes`, a file whose decoded positions would take more is decoded on demand:
 * its frame blocks are kept as they arrive, `frameInto` & co. decode the block a frame is in
 * (from a checkpoint when it fell behind), only `windowFrames` frames of positions are held,
 * and `decodeAhead()` fills that window ahead of the frame last asked for while idle.
 */
import initWasm, { CrbDecoder as WasmHandle } from '../pkg/crb_decoder.js';
import WARM_UP_FILE from '../pkg/crb_warmup.js';

/** Smallest module using a SIMD instruction (v128.const + i8x16.popcnt), as wasm-feature-detect. */
const SIMD_PROBE = new Uint8Array([
	0, 97, 115, 109, 1, 0, 0, 0, 1, 5, 1, 96, 0, 1, 123, 3, 2, 1, 0, 10, 10, 1, 8, 0, 65, 0, 253, 15, 253, 98, 11,
]);

let wasmExports = null;
let readyPromise = null;

/** Wraps an error thrown by the wasm side (already prefixed, with its `kind`) or by us. */
function decoderError( e ) {

	const message = e instanceof Error ? e.message : String( e );
	const error = new Error( message.startsWith( 'crb-decoder: ' ) ? message : 'crb-decoder: ' + message );
	if ( e?.kind ) error.kind = e.kind;
	return error;

}

class CrbDecoder {

	/**
	 * Whether this browser can run the decoder: WebAssembly with SIMD (Chrome 91+, Firefox 89+,
	 * Safari 16.4+).
	 */
	static get supported() {

		return typeof WebAssembly === 'object' && typeof WebAssembly.validate === 'function' && WebAssembly.validate( SIMD_PROBE );

	}

	/**
	 * Loads and compiles the .wasm once; later calls return the same promise.
	 * @param {string|URL|Response|BufferSource|WebAssembly.Module} [source] where the .wasm is;
	 *   default `../pkg/crb_decoder_bg.wasm` next to this module.
	 */
	static ready( source ) {

		if ( readyPromise === null ) {

			if ( ! CrbDecoder.supported ) return Promise.reject( new Error( 'crb-decoder: this browser lacks WebAssembly SIMD' ) );
			readyPromise = initWasm( source === undefined ? undefined : { module_or_path: source } ).then( ( exports ) => {

				wasmExports = exports;

			} );

		}

		return readyPromise;

	}

	/**
	 * A decoder for a file that arrives in pieces: `push()` each chunk as it comes.
	 * @param {{maxMemoryBytes?: number, frameMemoryBytes?: number}} [options]
	 */
	static stream( options = {} ) {

		CrbDecoder._checkReady();
		return new CrbDecoder( new WasmHandle( options.maxMemoryBytes, options.frameMemoryBytes ) );

	}

	/**
	 * Opens a complete file. Throws on a malformed, corrupt or truncated file.
	 * @param {Uint8Array} bytes
	 */
	static fromBytes( bytes ) {

		CrbDecoder._checkReady();
		try {

			return new CrbDecoder( WasmHandle.fromBytes( bytes ) );

		} catch ( e ) {

			throw decoderError( e );

		}

	}

	/**
	 * Decodes a small built-in file (4 KB) `runs` times, every frame, so that the browser
	 * optimises the decoder's code before a real file arrives; call it while the file is on its
	 * way. V8 runs a wasm function in a baseline tier until it has run enough, and one call
	 * decodes a whole block of frames, so a file's first blocks would otherwise decode
	 * unoptimised: a 16-frame block of sph_dragon at 10 mm (46,076 particles) took 160–240 ms
	 * in a fresh page of headless Chromium, 67–106 ms after 20 runs of this. (Files start with
	 * a one-frame block, so frame 0 shows early either way.) The optimised code is
	 * compiled in the background, so the gain comes a little after the call (BENCHMARKS.md).
	 * About 2–4 ms a run.
	 * @param {number} [runs]
	 * @returns {number} milliseconds spent
	 */
	static warmUp( runs = 1 ) {

		const t = performance.now();
		for ( let i = 0; i < runs; i ++ ) {

			const dec = CrbDecoder.fromBytes( WARM_UP_FILE );
			const out = new Float32Array( dec.header.nodes * 3 );
			for ( let f = 0; f < dec.header.frames; f ++ ) dec.frameInto( f, out );
			dec.dispose();

		}

		return performance.now() - t;

	}

	static _checkReady() {

		if ( wasmExports === null ) throw new Error( 'crb-decoder: await CrbDecoder.ready() first' );

	}

	/** @private use `stream()` or `fromBytes()`. */
	constructor( handle ) {

		this._handle = handle;
		this._header = null;

	}

	/** Feeds the next chunk of a stream (any split works). Chainable. */
	push( chunk ) {

		this._call( () => this._handle.push( chunk ) );
		return this;

	}

	/** Ends a stream; throws `crb-decoder: truncated file: …` when it stopped early. Chainable. */
	finish() {

		this._call( () => this._handle.finish() );
		return this;

	}

	/** Whether the header and static tables are in (frames may still be streaming). */
	get hasHeader() {

		return this._handle !== null && this._handle.hasHeader();

	}

	/** Whether the whole file up to its end section has been parsed. */
	get isComplete() {

		return this._handle !== null && this._handle.isComplete();

	}

	/** Frames decodable now: 0..framesReady-1. Grows while a stream arrives. */
	get framesReady() {

		return this._handle === null ? 0 : this._handle.framesReady();

	}

	/**
	 * Frames of positions held at most when the file is decoded on demand (see
	 * `frameMemoryBytes`), or null when every decoded frame is kept. Known with the header.
	 */
	get windowFrames() {

		return this._handle === null ? null : this._handle.windowFrames() ?? null;

	}

	/** The frames whose positions are held now: `{from, to}` (to exclusive). */
	get heldFrames() {

		return this._handle === null ? { from: 0, to: 0 } : { from: this._handle.residentFrom(), to: this._handle.residentTo() };

	}

	/**
	 * With a window: decodes the next block ahead of the frame last asked for, if it has
	 * arrived and fits; returns whether it did (call again while idle). False without a window.
	 */
	decodeAhead() {

		return this._call( () => this._handle.decodeAhead() );

	}

	/**
	 * The header: `{frames, nodes, eps, frameRate, units, bboxMin, bboxMax, rbCount, crbCount,
	 * unCount, profile, hasFaces, hasColors, sections: [[name, bytes], …]}`.
	 */
	get header() {

		if ( this._header === null ) this._header = JSON.parse( this._call( () => this._handle.headerJson() ) );
		return this._header;

	}

	/** RB index of each node (0xFFFFFFFF for an unassigned node). A new Uint32Array. */
	nodeRb() {

		return this._call( () => this._handle.nodeRb() );

	}

	/** Node index of each unassigned node, in UN order. A new Uint32Array. */
	unNodes() {

		return this._call( () => this._handle.unNodes() );

	}

	/** Frame-0 positions the RB transforms apply to, nodes×3. A new Float32Array. */
	referencePositions() {

		return this._call( () => this._handle.referencePositions() );

	}

	/** Triangles, faces×3 node indices (Uint32Array), or null for a point scene. */
	faces() {

		return this._call( () => this._handle.faces() ) ?? null;

	}

	/** Per-node RGB8 colours, nodes×3 (Uint8Array), or null. */
	colors() {

		return this._call( () => this._handle.colors() ) ?? null;

	}

	/** Reconstructs frame `f` (nodes×3 floats) into `out`. Returns `out`. */
	frameInto( f, out ) {

		const n = this.header.nodes * 3;
		this._checkOut( out, n, 'frameInto' );
		this._call( () => this._handle.decodeFrame( f ) );
		out.set( new Float32Array( wasmExports.memory.buffer, this._handle.positionsPtr(), n ) );
		return out;

	}

	/** Frame `f`'s RB transforms, 12 floats per RB (row-major 3×4, p = M·ref + t), into `out`. */
	rbTransformsInto( f, out ) {

		const n = this.header.rbCount * 12;
		this._checkOut( out, n, 'rbTransformsInto' );
		this._call( () => this._handle.decodeTransforms( f ) );
		if ( n > 0 ) out.set( new Float32Array( wasmExports.memory.buffer, this._handle.transformsPtr(), n ) );
		return out;

	}

	/** Frame `f`'s unassigned-node positions, 3 floats per UN (in `unNodes()` order), into `out`. */
	unPositionsInto( f, out ) {

		const n = this.header.unCount * 3;
		this._checkOut( out, n, 'unPositionsInto' );
		this._call( () => this._handle.decodeUnPositions( f ) );
		if ( n > 0 ) out.set( new Float32Array( wasmExports.memory.buffer, this._handle.unPositionsPtr(), n ) );
		return out;

	}

	/** Live CRB index of each RB at frame `f` into `out` (Uint32Array); returns the live CRB count. */
	rbCrbInto( f, out ) {

		const n = this.header.rbCount;
		this._checkOut( out, n, 'rbCrbInto' );
		const live = this._call( () => this._handle.decodeRbCrb( f ) );
		if ( n > 0 ) out.set( new Uint32Array( wasmExports.memory.buffer, this._handle.rbCrbPtr(), n ) );
		return live;

	}

	/** Frees the wasm-side handle and its buffers. The decoder is unusable afterwards. */
	dispose() {

		if ( this._handle !== null ) {

			this._handle.free();
			this._handle = null;

		}

	}

	_checkOut( out, n, what ) {

		if ( ! ArrayBuffer.isView( out ) || out.length < n ) {

			throw new Error( `crb-decoder: ${what} needs an output array of at least ${n} elements` );

		}

	}

	_call( fn ) {

		if ( this._handle === null ) throw new Error( 'crb-decoder: decoder was disposed' );
		try {

			return fn();

		} catch ( e ) {

			throw decoderError( e );

		}

	}

}

export { CrbDecoder };
