/**
 * crb-loader.js: main-thread side of the decoder Worker.
 *
 *     const loader = new CrbLoader()
 *         .setOnProgress( ( loaded, total ) => … )
 *         .setOnHeader( ( header, staticData ) => … )   // first frames can follow at once
 *         .setOnFrames( ( framesReady ) => … )
 *         .setOnComplete( ( bytes ) => … )
 *         .setOnError( ( error ) => … );
 *     loader.load( urlOrFileOrBlob );
 *     const frame = await loader.requestFrame( 12, { gpu: true, cpu: false, crb: false } );
 *     loader.recycle( frame );                           // hand its buffers back (transferred)
 *     loader.dispose();
 *
 * A loader may start before anyone listens (the page starts the download before three.js has
 * loaded): it keeps what arrived (`header`, `staticData`, `framesReady`, `complete`, `error`)
 * for a late listener to pick up.
 *
 * One loader opens one file; `dispose()` terminates its worker. Errors are `Error`s whose
 * message starts with the module that raised them (`crb-decoder: truncated file: …`).
 */
class CrbLoader {

	constructor() {

		this._worker = null;
		this._nextId = 1;
		this._pending = new Map();
		this._recycled = [];
		this._onProgress = () => {};
		this._onHeader = () => {};
		this._onFrames = () => {};
		this._onComplete = () => {};
		this._onError = () => {};
		this.header = null;
		this.framesReady = 0;
		this.complete = false;
		this.bytesLoaded = 0;
		this.bytesTotal = null;
		this.staticData = null;
		this.timing = null;
		this.error = null;
		this.source = null;

	}

	setOnProgress( fn ) { this._onProgress = fn; return this; }
	setOnHeader( fn ) { this._onHeader = fn; return this; }
	setOnFrames( fn ) { this._onFrames = fn; return this; }
	setOnComplete( fn ) { this._onComplete = fn; return this; }
	setOnError( fn ) { this._onError = fn; return this; }

	/**
	 * Starts streaming a file: a URL (string or URL) or a File/Blob (from a picker or a drop).
	 * Chainable.
	 */
	load( source ) {

		if ( this._worker !== null ) throw new Error( 'crb-loader: load() called twice; make a new loader per file' );
		this.source = source;
		this._worker = new Worker( new URL( './decoder-worker.js', import.meta.url ), { type: 'module' } );
		this._worker.onmessage = ( e ) => this._onMessage( e.data );
		this._worker.onerror = ( e ) => {

			e.preventDefault();
			this._fail( new Error( 'crb-loader: worker failed: ' + ( e.message || 'could not start the decoder worker' ) ) );

		};

		if ( source instanceof Blob ) this._worker.postMessage( { type: 'open', blob: source } );
		else this._worker.postMessage( { type: 'open', url: new URL( String( source ), location.href ).href } );
		return this;

	}

	/**
	 * Decodes frame `f` in the worker. `want.gpu`: RB transform + UN textures; `want.cpu`: all
	 * positions; `want.crb`: live CRB per RB. Resolves with the worker's frame message.
	 */
	requestFrame( f, want ) {

		if ( this._worker === null ) return Promise.reject( new Error( 'crb-loader: no file loaded' ) );
		const id = this._nextId ++;
		const recycle = this._recycled;
		this._recycled = [];
		this._worker.postMessage( { type: 'frame', id, frame: f, gpu: !! want.gpu, cpu: !! want.cpu, crb: !! want.crb, recycle }, recycle );
		return new Promise( ( resolve, reject ) => this._pending.set( id, { resolve, reject } ) );

	}

	/** Hands a frame's buffers back to the worker with the next request (no allocation churn). */
	recycle( frame ) {

		for ( const key of [ 'rbTex', 'unTex', 'positions', 'rbCrb' ] ) {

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
		this.staticData = null;

	}

	_fail( error ) {

		if ( this.error === null ) this.error = error;
		this._onError( error );

	}

	_onMessage( msg ) {

		switch ( msg.type ) {

			case 'progress':
				this.bytesLoaded = msg.loaded;
				this.bytesTotal = msg.total;
				this._onProgress( msg.loaded, msg.total );
				break;
			case 'header':
				this.header = msg.header;
				this.timing = msg.timing;
				this.staticData = msg.staticData;
				this._onHeader( msg.header, msg.staticData );
				break;
			case 'frames':
				this.framesReady = msg.framesReady;
				this._onFrames( msg.framesReady );
				break;
			case 'complete':
				this.complete = true;
				this._onComplete( msg.bytes );
				break;
			case 'frame': {

				const p = this._pending.get( msg.id );
				this._pending.delete( msg.id );
				if ( p ) p.resolve( msg );
				break;

			}

			case 'error': {

				const error = new Error( msg.message );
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
