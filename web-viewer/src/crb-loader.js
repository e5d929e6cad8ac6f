/**
 * crb-loader.js: main-thread side of the decoder Worker; one loader streams one file.
 *
 *     const loader = new CrbLoader();
 *     loader.addEventListener( 'header', ( e ) => … e.detail.header, e.detail.staticData );
 *     loader.addEventListener( 'progress', … );   // bytesLoaded / bytesTotal changed
 *     loader.addEventListener( 'frames', … );     // framesReady grew
 *     loader.addEventListener( 'complete', … );   // the whole file arrived and checked
 *     loader.addEventListener( 'error', ( e ) => … e.detail.error );
 *     loader.load( urlOrFileOrBlob, { prefetch: { gpu: true, normals: true } } );  // frame 0 comes unasked
 *     loader.load( url, { frameMemory: 64 << 20 } );  // a file whose positions take more is decoded on demand
 *     loader.addEventListener( 'held', … );       // heldFrames changed (decoded on demand only)
 *     const frame = await loader.requestFrame( 12, { gpu: true, cpu: false, crb: false, normals: false } );
 *     loader.recycle( frame );                    // hand its buffers back (transferred)
 *     loader.dispose();                           // terminates the worker
 *
 * A loader may start before anyone listens (the player starts the download before three.js has
 * loaded): it keeps what arrived (`header`, `staticData`, `framesReady`, `complete`, `error`)
 * for a late listener to pick up.
 *
 * Every worker on the page instantiates the one WebAssembly.Module compiled here (once, by
 * streaming compilation, while the worker starts and the file's first bytes arrive).
 *
 * Errors are `Error`s whose message starts with the module that raised them
 * (`crb-decoder: truncated file: …`); the decoder's also carry its error `kind` as data
 * (`'truncated'`, `'unsupported-version'`, …). `CrbLoader.errorType()` sorts them for people.
 */
import { CrbAssets } from './crb-assets.js';

let decoderModule = null;
/** `CrbLoader.errorType` of each decoder error kind (`CrbDecoderErrorKind`, crb-decoder.d.ts). */
const DECODER_ERROR_TYPES = {
	'bad-signature': 'format',
	'unsupported-version': 'version',
	'truncated': 'truncated',
	'trailing-bytes': 'corrupt',
	'checksum': 'corrupt',
	'malformed': 'corrupt',
	'limit-exceeded': 'too-large',
	'bad-request': 'decoder',
};
/** The id of the worker's unasked first frame (requests count from 1). */
const PREFETCH_ID = 0;

class CrbLoader extends EventTarget {

	/** The decoder's compiled WebAssembly.Module, shared by every loader (compiled once). */
	static decoderModule() {

		if ( decoderModule === null ) {

			const url = CrbAssets.wasmUrl;
			decoderModule = WebAssembly.compileStreaming( fetch( url ) )
				// A server that sends the .wasm without `application/wasm` defeats streaming only.
				.catch( () => fetch( url ).then( ( r ) => {

					if ( ! r.ok ) throw new Error( `crb-loader: ${url}: HTTP ${r.status}` );
					return r.arrayBuffer();

				} ).then( ( bytes ) => WebAssembly.compile( bytes ) ) );
			decoderModule.catch( () => { decoderModule = null; } ); // let a later loader retry

		}

		return decoderModule;

	}

	/**
	 * What kind of failure an error from a loader or player is: 'unsupported' (no WebGL or no
	 * WebAssembly SIMD here), 'network' (HTTP, fetch), 'truncated', 'format' (not a .crb),
	 * 'version' (a .crb of a format this player does not read), 'corrupt' (CRC, malformed data,
	 * bytes after the end), 'too-large' (over the decoder's memory budget), or 'decoder'
	 * (anything else). A decoder error is sorted by its `kind`; only the others by message.
	 */
	static errorType( error ) {

		if ( error?.kind ) return DECODER_ERROR_TYPES[ error.kind ] ?? 'decoder';
		const m = error instanceof Error ? error.message : String( error );
		if ( /WebGL|WebAssembly SIMD/.test( m ) ) return 'unsupported';
		if ( /HTTP \d|Failed to fetch|NetworkError|network/i.test( m ) ) return 'network';
		return 'decoder';

	}

	constructor() {

		super();
		this._worker = null;
		this._nextId = 1;
		this._pending = new Map();
		this._recycled = [];
		this._prefetchWant = null;
		this._prefetched = null;
		this.header = null;
		this.framesReady = 0;
		this.complete = false;
		this.bytesLoaded = 0;
		this.bytesTotal = null;
		this.staticData = null;
		this.timing = null;
		this.error = null;
		this.source = null;
		/** Frames of positions the worker holds at most (decoded on demand), or null: all kept. */
		this.windowFrames = null;
		/** The frames whose positions the worker holds: {from, to} (decoded on demand). */
		this.heldFrames = null;
		/** The most frames the worker has held at once (decoded on demand). */
		this.heldMax = 0;
		/** Frames the worker decoded ahead of the play head, and the ms that took (its speed). */
		this.aheadFrames = 0;
		this.aheadMs = 0;

	}

	/**
	 * Starts streaming a file: a URL (string or URL) or a File/Blob (from a picker or a drop).
	 * `prefetch` (the wants of requestFrame): the worker decodes frame 0 so as soon as it can and
	 * sends it unasked, for takePrefetched(); the first frame then costs no round trip through a
	 * main thread that is busy starting up. `frameMemory` (bytes): when the file's decoded
	 * positions would take more, the worker keeps its blocks and decodes them on demand into a
	 * window of that many bytes, dropping what falls behind (CrbDecoder.stream). Chainable.
	 */
	load( source, { prefetch = null, frameMemory = null } = {} ) {

		if ( this._worker !== null ) throw new Error( 'crb-loader: load() called twice; make a new loader per file' );
		this.source = source;
		this._prefetchWant = prefetch;
		const worker = new Worker( CrbAssets.workerUrl, { type: 'module' } );
		this._worker = worker;
		worker.onmessage = ( e ) => this._onMessage( e.data );
		worker.onerror = ( e ) => {

			e.preventDefault();
			this._fail( new Error( 'crb-loader: worker failed: ' + ( e.message || 'could not start the decoder worker' ) ) );

		};

		if ( source instanceof Blob ) {

			worker.postMessage( { type: 'open', blob: source, prefetch, frameMemory } );

		} else {

			// The download starts here, now, not once the worker has started (a few hundred ms
			// on a busy phone); the worker gets the response body as a transferred stream.
			const url = new URL( String( source ), location.href ).href;
			worker.postMessage( { type: 'open', url, prefetch, frameMemory } );
			this._fetchFor( worker, url );

		}

		CrbLoader.decoderModule().then(
			( module ) => worker.postMessage( { type: 'module', module } ),
			( e ) => this._fail( new Error( 'crb-loader: could not load the decoder: ' + e.message ) ),
		);
		return this;

	}

	/** Fetches `url` and hands the body to the worker ('body' message). */
	_fetchFor( worker, url ) {

		const send = ( msg, transfer ) => {

			if ( this._worker === worker ) worker.postMessage( { type: 'body', ...msg }, transfer );

		};

		fetch( url ).then( ( r ) => {

			if ( this._worker !== worker || ! r.ok ) {

				r.body?.cancel(); // disposed meanwhile, or nothing to decode
				return send( { error: `crb-loader: ${url}: HTTP ${r.status} ${r.statusText}` } );

			}

			const length = r.headers.get( 'content-length' );
			try {

				send( { stream: r.body, total: length === null ? null : Number( length ) }, [ r.body ] );

			} catch {

				// No transferable streams (Safari): the worker downloads the file itself.
				r.body.cancel();
				send( { refetch: true } );

			}

		}, ( e ) => send( { error: `crb-loader: ${url}: ${e.message}` } ) );

	}

	/**
	 * Decodes frame `f` in the worker. `want.gpu`: RB transform + UN textures; `want.cpu`: all
	 * positions; `want.crb`: live CRB per RB; `want.normals`: vertex normals (mesh files: the
	 * UN-bearing faces' vertices on the GPU path, every vertex on the CPU path). Resolves with
	 * the worker's frame message.
	 */
	requestFrame( f, want ) {

		if ( this._worker === null ) return Promise.reject( new Error( 'crb-loader: no file loaded' ) );
		const id = this._nextId ++;
		const recycle = this._recycled;
		this._recycled = [];
		this._worker.postMessage( { type: 'frame', id, frame: f, gpu: !! want.gpu, cpu: !! want.cpu, crb: !! want.crb, normals: !! want.normals, recycle }, recycle );
		return new Promise( ( resolve, reject ) => this._pending.set( id, { resolve, reject } ) );

	}

	/**
	 * The prefetched frame message when it is frame `f` decoded for these `want`s (once; else
	 * null, and a prefetched frame that can no longer be used is dropped).
	 */
	takePrefetched( f, want ) {

		const frame = this._prefetched;
		if ( ! frame ) return null;
		this._prefetched = null;
		const w = this._prefetchWant;
		const same = f === frame.frame && [ 'gpu', 'cpu', 'crb', 'normals' ].every( ( k ) => !! w[ k ] === !! want[ k ] );
		return same ? frame : null;

	}

	/** Hands a frame's buffers back to the worker with the next request (no allocation churn). */
	recycle( frame ) {

		for ( const key of [ 'rbTex', 'unTex', 'positions', 'rbCrb', 'normals' ] ) {

			const a = frame[ key ];
			if ( a && a.buffer.byteLength > 0 && this._recycled.length < 16 ) this._recycled.push( a.buffer );
			frame[ key ] = null;

		}

	}

	/** Terminates the worker; pending requests reject. */
	dispose() {

		if ( this._worker !== null ) {

			this._worker.terminate();
			this._worker = null;

		}

		for ( const { reject } of this._pending.values() ) reject( new Error( 'crb-loader: disposed' ) );
		this._pending.clear();
		this._recycled = [];
		this._prefetched = null;
		this.staticData = null;

	}

	_emit( type, detail ) {

		this.dispatchEvent( new CustomEvent( type, { detail } ) );

	}

	_fail( error ) {

		if ( this.error !== null ) return; // the first error is the cause
		this.error = error;
		this._emit( 'error', { error } );

	}

	_onMessage( msg ) {

		switch ( msg.type ) {

			case 'progress':
				this.bytesLoaded = msg.loaded;
				this.bytesTotal = msg.total;
				this._emit( 'progress', { loaded: msg.loaded, total: msg.total } );
				break;
			case 'header':
				this.header = msg.header;
				this.timing = msg.timing;
				this.staticData = msg.staticData;
				this.windowFrames = msg.windowFrames;
				this._emit( 'header', { header: msg.header, staticData: msg.staticData } );
				break;
			case 'held':
				this.heldFrames = { from: msg.from, to: msg.to };
				this.heldMax = Math.max( this.heldMax, msg.to - msg.from );
				this.aheadFrames += msg.aheadFrames;
				this.aheadMs += msg.aheadMs;
				this._emit( 'held', this.heldFrames );
				break;
			case 'frames':
				this.framesReady = msg.framesReady;
				this._emit( 'frames', { framesReady: msg.framesReady } );
				break;
			case 'complete':
				this.complete = true;
				this._emit( 'complete', { bytes: msg.bytes } );
				break;
			case 'frame': {

				if ( msg.id === PREFETCH_ID ) {

					this._prefetched = msg; // the 'frames' message right after makes a viewer take it
					break;

				}

				const p = this._pending.get( msg.id );
				this._pending.delete( msg.id );
				if ( p ) p.resolve( msg );
				break;

			}

			case 'error': {

				const error = new Error( msg.message );
				if ( msg.kind ) error.kind = msg.kind;
				const p = msg.id !== undefined ? this._pending.get( msg.id ) : undefined;
				if ( p ) {

					this._pending.delete( msg.id );
					p.reject( error );

				} else {

					this._fail( error );

				}

				break;

			}

		}

	}

}

export { CrbLoader };
