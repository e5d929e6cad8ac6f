/**
 * decoder-worker.js: the module Worker that downloads and decodes a `.crb` off the main thread.
 *
 * Messages in (from CrbLoader):
 *   {type: 'open', url, prefetch, frameMemory} | {type: 'open', blob, prefetch, frameMemory}
 *                                          start streaming a file (one per worker); prefetch: the
 *                                          wants of a 'frame' request for frame 0, decoded as soon
 *                                          as it can be and sent unasked (id 0), or null;
 *                                          frameMemory: bytes of decoded positions to hold at most
 *                                          (CrbDecoder.stream's frameMemoryBytes), or null
 *   {type: 'body', stream, total} | {type: 'body', error} | {type: 'body', refetch: true}
 *                                          the URL's response body, fetched by CrbLoader and
 *                                          transferred (or why not; refetch: fetch it here)
 *   {type: 'module', module}               the decoder's compiled WebAssembly.Module (shared by
 *                                          every worker of the page)
 *   {type: 'frame', id, frame, gpu, cpu, crb, normals, recycle: [ArrayBuffer…]}
 *       decode one frame: gpu → RB transform + UN position textures, cpu → all positions,
 *       crb → live CRB per RB, normals → vertex normals (mesh files; CrbNormals).
 *       `recycle` hands back earlier buffers for reuse (transferred).
 * Messages out:
 *   {type: 'progress', loaded, total}      bytes so far (total: null when unknown)
 *   {type: 'header', header, staticData, windowFrames}   once the tables before the first frame
 *                                          block are in; windowFrames: frames held at most when the
 *                                          file is decoded on demand, else null
 *   {type: 'held', from, to, aheadFrames, aheadMs}   the frames whose positions are held
 *                                          (decoded on demand), and those decoded ahead just now
 *   {type: 'frames', framesReady}          more frames decodable
 *   {type: 'complete', bytes}              the whole file arrived and checked
 *   {type: 'frame', id, frame, rbTex, unTex, positions, rbCrb, normals, liveCrb, decodeMs}
 *   {type: 'error', message, kind?, id?}   message starts with the module name; kind: the
 *                                          decoder's error kind (crb-decoder.d.ts), if it was one
 * Every ArrayBuffer sent is transferred, not copied.
 */
import { CrbDecoder } from './crb-decoder.js';
import { CrbLayout } from './crb-layout.js';
import { CrbNormals } from './crb-normals.js';

/** Bytes pushed into the decoder at a time. */
const PUSH_SLICE_BYTES = 16 * 1024;
/** Most warm-up decodes while the first bytes are awaited (CrbDecoder.warmUp; 40–90 ms). */
const WARM_UP_RUNS = 20;
/**
 * How long the worker waits for the first bytes before it warms up: bytes that come sooner are
 * local or cached, and a small file then loaded 43–78 ms later with a warm-up than without.
 */
const WARM_UP_AFTER_MS = 30;

/** Now, in ms since the epoch: the load's timing, comparable with the page's clock. */
const epochNow = () => performance.timeOrigin + performance.now();

/** Resolves after the messages already queued for this worker have been handled. */
const yieldChannel = new MessageChannel();
const yieldWaiters = [];
yieldChannel.port1.onmessage = () => yieldWaiters.shift()();
function yieldToMessages() {

	return new Promise( ( resolve ) => {

		yieldWaiters.push( resolve );
		yieldChannel.port2.postMessage( 0 );

	} );

}

class DecoderWorker {

	constructor( scope ) {

		this._scope = scope;
		this._decoder = null;
		this._framesReady = 0;
		this._failed = null;
		this._pool = new Map(); // byteLength → [ArrayBuffer]
		this._unScratch = null;
		this._normals = null;
		this._ahead = false;
		this._module = new Promise( ( resolve ) => { this._gotModule = resolve; } );
		this._body = new Promise( ( resolve ) => { this._gotBody = resolve; } );
		scope.onmessage = ( e ) => this._onMessage( e.data );

	}

	_post( msg, transfer = [] ) {

		this._scope.postMessage( msg, transfer );

	}

	async _onMessage( msg ) {

		try {

			if ( msg.type === 'open' ) await this._open( msg );
			else if ( msg.type === 'module' ) this._gotModule( msg.module );
			else if ( msg.type === 'body' ) this._gotBody( msg );
			else if ( msg.type === 'frame' ) this._frame( msg );

		} catch ( e ) {

			const message = e instanceof Error ? e.message : String( e );
			this._post( { type: 'error', message: message.startsWith( 'crb-' ) ? message : 'decoder-worker: ' + message, kind: e?.kind, id: msg.id } );

		}

	}

	async _open( msg ) {

		// Absolute times (ms since the epoch) of the load's steps, sent with the header.
		this._timing = { workerStart: performance.timeOrigin, open: epochNow() };
		this._prefetch = msg.prefetch;
		await CrbDecoder.ready( await this._module );
		this._timing.wasmReady = epochNow();
		let bytesIn = false;
		this._warmUp( () => bytesIn );
		this._decoder = CrbDecoder.stream( msg.frameMemory == null ? {} : { frameMemoryBytes: msg.frameMemory } );
		let stream, total = null;
		if ( msg.blob ) {

			stream = msg.blob.stream();
			total = msg.blob.size;

		} else {

			const body = await this._body;
			if ( body.error ) throw new Error( body.error );
			if ( body.refetch ) {

				const r = await fetch( msg.url );
				if ( ! r.ok ) throw new Error( `decoder-worker: ${msg.url}: HTTP ${r.status} ${r.statusText}` );
				const length = r.headers.get( 'content-length' );
				total = length === null ? null : Number( length );
				stream = r.body;

			} else {

				( { stream, total } = body );

			}

		}

		const reader = stream.getReader();
		let loaded = 0;
		this._post( { type: 'progress', loaded, total } );
		let headerSent = false;
		// The header once it is in, then the frames newly ready.
		const announce = () => {

			if ( ! headerSent && this._decoder.hasHeader ) {

				this._timing.header = epochNow();
				this._sendHeader();
				headerSent = true;

			}

			this._sendFramesReady();
			this._decodeAhead();

		};
		try {

			for ( ;; ) {

				const { done, value } = await reader.read();
				bytesIn = true;
				if ( done ) break;
				if ( loaded === 0 ) this._timing.firstBytes = epochNow();
				// Pushed in slices, so the header (and each block) is announced as soon as it is
				// in, not after the rest of a large network chunk; after each slice, pending frame
				// requests get their turn (playback starts while the download goes on).
				for ( let at = 0; at < value.byteLength; at += PUSH_SLICE_BYTES ) {

					const slice = value.subarray( at, Math.min( value.byteLength, at + PUSH_SLICE_BYTES ) );
					loaded += slice.byteLength;
					this._decoder.push( slice );
					announce();
					if ( headerSent ) await yieldToMessages();

				}

				this._post( { type: 'progress', loaded, total } );

			}

			this._decoder.finish();

		} catch ( e ) {

			reader.cancel().catch( () => {} );
			this._failed = e;
			// The frames decoded before the damage still play, even when they came in the
			// same slice as the damage (a short first block often does).
			try {

				announce();

			} catch {

				// The first error is the one to report.

			}

			throw e;

		}

		announce();
		this._post( { type: 'complete', bytes: loaded } );

	}

	/**
	 * Warms the decoder's code up (CrbDecoder.warmUp) in the time before the file's first bytes
	 * come, if they are not there within WARM_UP_AFTER_MS: one decode at a time, stopping when
	 * they come (`arrived()`), so the load waits for one decode (2–4 ms) at most.
	 */
	async _warmUp( arrived ) {

		await new Promise( ( resolve ) => setTimeout( resolve, WARM_UP_AFTER_MS ) );
		for ( let i = 0; i < WARM_UP_RUNS && ! arrived(); i ++ ) {

			if ( i === 0 ) this._timing.warmUpStart = epochNow();
			try {

				CrbDecoder.warmUp();

			} catch ( e ) {

				console.warn( e );
				return;

			}

			this._timing.warmUpEnd = epochNow();
			await yieldToMessages();

		}

	}

	/**
	 * Decoding on demand: fills the window ahead of the frame last asked for, a block at a time,
	 * letting frame requests in between, until it is full or every block that arrived is decoded.
	 * Without a window (every frame decoded as it arrives) there is nothing to do.
	 */
	async _decodeAhead() {

		if ( this._ahead || this._decoder === null || this._decoder.windowFrames === null ) return;
		this._ahead = true;
		try {

			for ( ;; ) {

				const t = performance.now(), before = this._decoder.heldFrames.to;
				if ( ! this._decoder.decodeAhead() ) break;
				this._sendHeld( this._decoder.heldFrames.to - before, performance.now() - t );
				await yieldToMessages();

			}

		} catch ( e ) {

			this._post( { type: 'error', message: e.message, kind: e.kind } );

		} finally {

			this._ahead = false;

		}

	}

	/** The frames held now, and those just decoded ahead (how many, in how many ms). */
	_sendHeld( aheadFrames = 0, aheadMs = 0 ) {

		const { from, to } = this._decoder.heldFrames;
		this._post( { type: 'held', from, to, aheadFrames, aheadMs } );

	}

	_sendFramesReady() {

		const ready = this._decoder.framesReady;
		if ( ready !== this._framesReady ) {

			this._framesReady = ready;
			// Before 'frames', so that whoever it wakes finds frame 0 there.
			if ( this._prefetch ) this._frame( { ...this._prefetch, id: 0, frame: 0 } );
			this._prefetch = null;
			this._post( { type: 'frames', framesReady: ready } );

		}

	}

	_sendHeader() {

		const d = this._decoder;
		const header = d.header;
		const positions = d.referencePositions();
		const reference = positions.slice(); // the worker's copy (per-frame normals)
		const nodeRb = d.nodeRb();
		const unNodes = d.unNodes();
		// Per-node slot for the GPU path: the RB index (≥ 0), or −(UN index + 1).
		const slot = new Float32Array( header.nodes );
		for ( let i = 0; i < nodeRb.length; i ++ ) slot[ i ] = nodeRb[ i ] === CrbLayout.NO_RB ? - 1 : nodeRb[ i ];
		for ( let u = 0; u < unNodes.length; u ++ ) slot[ unNodes[ u ] ] = - ( u + 1 );
		const faces = d.faces();
		const colors = d.colors();
		const rbBounds = this._rbBounds( header.rbCount, positions, nodeRb );
		const staticData = { positions, nodeRb, unNodes, slot, faces, colors, rbBounds, normals: null, normSlot: null, normCount: 0 };
		const transfer = [ positions.buffer, nodeRb.buffer, unNodes.buffer, slot.buffer, rbBounds.buffer ];
		if ( faces ) {

			this._normals = new CrbNormals( faces, reference, slot.slice() );
			// Copies: the worker keeps its own for the per-frame work.
			staticData.normals = this._normals.reference.slice();
			staticData.normSlot = this._normals.normSlot.slice();
			staticData.normCount = this._normals.vertices.length;
			transfer.push( staticData.normals.buffer, staticData.normSlot.buffer );
			staticData.faces = faces.slice();
			transfer.push( staticData.faces.buffer );

		}

		if ( colors ) transfer.push( colors.buffer );
		this._post( { type: 'header', header, staticData, windowFrames: d.windowFrames, timing: this._timing }, transfer );

	}

	/** Each RB's reference bounding box, 6 floats (min xyz, max xyz); empty RBs stay inverted. */
	_rbBounds( rbCount, positions, nodeRb ) {

		const b = new Float32Array( rbCount * 6 );
		for ( let r = 0; r < rbCount; r ++ ) b.set( [ Infinity, Infinity, Infinity, - Infinity, - Infinity, - Infinity ], r * 6 );
		for ( let i = 0; i < nodeRb.length; i ++ ) {

			const r = nodeRb[ i ];
			if ( r === CrbLayout.NO_RB ) continue;
			for ( let k = 0; k < 3; k ++ ) {

				const v = positions[ i * 3 + k ];
				if ( v < b[ r * 6 + k ] ) b[ r * 6 + k ] = v;
				if ( v > b[ r * 6 + 3 + k ] ) b[ r * 6 + 3 + k ] = v;

			}

		}

		return b;

	}

	_take( ctor, length ) {

		const bytes = length * ctor.BYTES_PER_ELEMENT;
		const list = this._pool.get( bytes );
		const buf = list && list.length ? list.pop() : new ArrayBuffer( bytes );
		return new ctor( buf );

	}

	_frame( msg ) {

		if ( this._failed !== null && ( this._decoder === null || ! this._decoder.hasHeader ) ) throw this._failed;
		if ( this._decoder === null || ! this._decoder.hasHeader ) throw new Error( 'decoder-worker: no file open' );
		for ( const buf of msg.recycle || [] ) {

			if ( ! this._pool.has( buf.byteLength ) ) this._pool.set( buf.byteLength, [] );
			const list = this._pool.get( buf.byteLength );
			if ( list.length < 4 ) list.push( buf );

		}

		const d = this._decoder;
		const h = d.header;
		const f = msg.frame;
		const t0 = performance.now();
		const out = { type: 'frame', id: msg.id, frame: f, rbTex: null, unTex: null, positions: null, rbCrb: null, normals: null, liveCrb: 0, decodeMs: 0 };
		const normals = msg.normals && this._normals !== null;
		const transfer = [];
		if ( msg.gpu ) {

			// Laid out as the textures CrbObject uploads (CrbLayout): 12 floats per RB, in order.
			out.rbTex = this._take( Float32Array, CrbLayout.rbTexFloats( h.rbCount ) );
			d.rbTransformsInto( f, out.rbTex );
			out.unTex = this._take( Float32Array, CrbLayout.unTexFloats( h.unCount ) );
			if ( this._unScratch === null ) this._unScratch = new Float32Array( h.unCount * 3 );
			if ( h.unCount > 0 ) {

				const un = d.unPositionsInto( f, this._unScratch );
				const tex = out.unTex;
				for ( let u = 0; u < h.unCount; u ++ ) {

					tex[ u * 4 ] = un[ u * 3 ];
					tex[ u * 4 + 1 ] = un[ u * 3 + 1 ];
					tex[ u * 4 + 2 ] = un[ u * 3 + 2 ];

				}

			}

			transfer.push( out.rbTex.buffer, out.unTex.buffer );
			if ( normals ) {

				out.normals = this._normals.gpuFrame( out.rbTex, this._unScratch, this._take( Float32Array, this._normals.texFloats ) );
				transfer.push( out.normals.buffer );

			}

		}

		if ( msg.cpu ) {

			out.positions = d.frameInto( f, this._take( Float32Array, h.nodes * 3 ) );
			transfer.push( out.positions.buffer );
			if ( normals && ! msg.gpu ) {

				out.normals = this._normals.cpuFrame( out.positions, this._take( Float32Array, h.nodes * 3 ) );
				transfer.push( out.normals.buffer );

			}

		}

		if ( msg.crb ) {

			out.rbCrb = this._take( Uint32Array, Math.max( 1, h.rbCount ) );
			out.liveCrb = d.rbCrbInto( f, out.rbCrb );
			transfer.push( out.rbCrb.buffer );

		}

		out.decodeMs = performance.now() - t0;
		this._post( out, transfer );
		if ( d.windowFrames !== null ) {

			this._sendHeld();
			this._decodeAhead();

		}

	}

}

new DecoderWorker( self );
