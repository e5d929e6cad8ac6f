/**
 * crb-player-element.js: `<crb-player>`, a `.crb` player for any page. The class only; the tag
 * is defined by crb-player.js (the package entry).
 *
 *     <crb-player src="scene.crb" autoplay loop controls color="rb" speed="1" poster="scene.jpg"></crb-player>
 *
 * Further attributes: framing="auto|whole|first|follow" (the camera; `follow` alone is the old
 * spelling of framing="follow"), shading="flat", path="cpu" (the CPU fallback), show-stats (the
 * stats panel starts open), frame-memory="64" (MiB of decoded positions held at most: a file
 * whose positions take more keeps its compressed blocks and decodes a window of frames ahead
 * of the play head, dropping those behind it; seeking back decodes again from a checkpoint).
 *
 *     player.addEventListener( 'load', ( e ) => e.detail.header );     // header known
 *     player.addEventListener( 'progress', ( e ) => e.detail );        // {bytesLoaded, bytesTotal, framesReady, frames}
 *     player.addEventListener( 'frame', ( e ) => e.detail.frame );     // a new frame is on screen
 *     player.addEventListener( 'ended', … );                          // reached the end (not looping)
 *     player.addEventListener( 'error', ( e ) => e.detail );           // {type, message}
 *     player.play(); player.pause(); await player.seek( 40 ); player.fit();
 *     const webm = await player.record();                              // one loop, as a Blob
 *     player.dispose();                                                // or just remove the element
 *
 * What it costs the page: the download starts as soon as the element is connected with a
 * `src`, in a Worker, before three.js (a chunk of its own, `import()`ed) has arrived. Every
 * player shares the one compiled decoder module (CrbLoader.decoderModule). A player takes a
 * WebGL context only once it is in view (IntersectionObserver); out of view it stops drawing
 * and pauses (and resumes when back), and when more than `CrbPlayer.maxContexts` players hold
 * a context, the one out of view longest gives its context back (its decoded file stays in
 * its worker). Removing the element frees its worker, context and buffers after a short
 * delay, which re-inserting it (a move in the DOM) cancels.
 */
import { CrbLoader } from './crb-loader.js';
import { CrbPlayerTemplate } from './crb-player-template.js';
import { CrbUi } from './crb-ui.js';

const COLOR_MODES = [ 'original', 'rb', 'crb', 'un' ];
const MIB = 1 << 20;
/**
 * Decoded positions a player holds at most by default (MiB): a phone's tab has a few hundred MB,
 * and a scene over this (sph_dragon's 46k particles × 81 frames is 43 MiB; 184k × 405 is 850)
 * plays from a window of frames instead.
 */
const DEFAULT_FRAME_MEMORY_MIB = 64;
const FRAMINGS = [ 'auto', 'whole', 'first', 'follow' ];
/** Removal frees everything after this long (ms), unless the element is connected again. */
const DISPOSE_DELAY_MS = 100;

/** Players holding a WebGL context. */
const liveViews = new Set();
let viewModule = null;
const importView = () => ( viewModule ??= import( './viewer-entry.js' ) );

const fire = ( el, type, detail ) => el.dispatchEvent( new CustomEvent( type, { detail, bubbles: true, composed: true } ) );

class CrbPlayer extends HTMLElement {

	/** Players that may hold a WebGL context at once (Chromium allows 16 per page). */
	static maxContexts = 8;

	static get observedAttributes() {

		return [ 'src', 'loop', 'controls', 'color', 'speed', 'poster', 'framing', 'follow', 'shading', 'path', 'show-stats' ];

	}

	constructor() {

		super();
		const root = this.attachShadow( { mode: 'open' } );
		const style = document.createElement( 'style' );
		style.textContent = CrbPlayerTemplate.css;
		const template = document.createElement( 'template' );
		template.innerHTML = CrbPlayerTemplate.html;
		root.append( style, template.content );
		this._el = { view: root.getElementById( 'view' ), poster: root.getElementById( 'poster' ), controls: root.querySelectorAll( '[data-control]' ) };
		this._ui = null;
		this._loader = null;
		this._source = null;
		this._viewer = null;
		this._creatingView = null;
		this._inView = false;
		this._hiddenSince = 0;
		this._wantPlay = false;
		this._pendingSeek = null;
		this._savedCamera = null;
		this._raf = 0;
		this._disposeTimer = 0;
		this._error = null;
		this._progress = { bytesLoaded: 0, framesReady: 0 };
		this._frameWaiters = [];
		this._endWaiters = [];
		this._intersection = new IntersectionObserver( ( entries ) => this._onIntersection( entries[ entries.length - 1 ] ) );
		this._resize = new ResizeObserver( () => this._viewer?.resize() );
		this._loaderListeners = {
			header: ( { detail } ) => fire( this, 'load', { header: detail.header } ),
			progress: () => this._onProgress(),
			frames: () => this._onProgress(),
			complete: () => this._onProgress(),
			error: ( { detail } ) => this._fail( detail.error ),
		};
		// Properties set on the element before it was upgraded (a plain object then) go through
		// the setters now.
		for ( const name of [ 'src', 'loop', 'controls', 'color', 'speed', 'poster', 'framing', 'follow', 'shading', 'autoplay' ] ) {

			if ( Object.prototype.hasOwnProperty.call( this, name ) ) {

				const value = this[ name ];
				delete this[ name ];
				this[ name ] = value;

			}

		}

	}

	// ---- attributes, reflected as properties ----

	get src() { return this.getAttribute( 'src' ) ?? ''; }
	set src( v ) { this.setAttribute( 'src', v ); }
	get autoplay() { return this.hasAttribute( 'autoplay' ); }
	set autoplay( v ) { this.toggleAttribute( 'autoplay', !! v ); }
	get loop() { return this.hasAttribute( 'loop' ); }
	set loop( v ) { this.toggleAttribute( 'loop', !! v ); }
	get controls() { return this.hasAttribute( 'controls' ); }
	set controls( v ) { this.toggleAttribute( 'controls', !! v ); }
	/**
	 * The camera: 'auto' (default: the whole animation's box, still, when it is at most twice
	 * frame 0's; else follow), 'whole', 'first' (frame 0's content, still) or 'follow'. Without
	 * a `framing` attribute, a `follow` attribute means 'follow'.
	 */
	get framing() {

		const f = this.getAttribute( 'framing' );
		if ( FRAMINGS.includes( f ) ) return f;
		return this.hasAttribute( 'follow' ) ? 'follow' : 'auto';

	}

	set framing( v ) { this.setAttribute( 'framing', v ); }
	/** framing === 'follow'. Setting true asks for 'follow'; false goes back to the default ('auto'). */
	get follow() { return this.framing === 'follow'; }
	set follow( v ) {

		if ( v ) {

			this.framing = 'follow';
			return;

		}

		this.removeAttribute( 'follow' );
		if ( this.getAttribute( 'framing' ) === 'follow' ) this.removeAttribute( 'framing' );

	}

	/** Colour mode: 'original' (default), 'rb', 'crb' or 'un'. */
	get color() { const c = this.getAttribute( 'color' ); return COLOR_MODES.includes( c ) ? c : 'original'; }
	set color( v ) { this.setAttribute( 'color', v ); }
	/** Playback speed, 1 = the file's frame rate. */
	get speed() { const s = Number( this.getAttribute( 'speed' ) ); return s > 0 ? s : 1; }
	set speed( v ) { this.setAttribute( 'speed', String( v ) ); }
	get poster() { return this.getAttribute( 'poster' ) ?? ''; }
	set poster( v ) { this.setAttribute( 'poster', v ); }
	/** Mesh shading: 'smooth' (default) or 'flat'. */
	get shading() { return this.getAttribute( 'shading' ) === 'flat' ? 'flat' : 'smooth'; }
	/** MiB of decoded positions held at most (the `frame-memory` attribute; read when a file opens). */
	get frameMemory() { const a = this.getAttribute( 'frame-memory' )?.trim(); const m = a ? Number( a ) : NaN; return m >= 0 ? m : DEFAULT_FRAME_MEMORY_MIB; }
	set frameMemory( v ) { this.setAttribute( 'frame-memory', String( v ) ); }
	set shading( v ) { this.setAttribute( 'shading', v ); }

	// ---- state ----

	/** The frame on screen (−1 before the first); setting it seeks. */
	get currentFrame() { return this._viewer ? this._viewer.shownFrame : - 1; }
	set currentFrame( f ) { this.seek( f ); }
	/** The frame playback is at (the one on screen or on its way). */
	get targetFrame() { return this._viewer ? this._viewer.state().targetFrame : this._pendingSeek ?? - 1; }
	/** Frames in the file (0 until its header is in). */
	get frames() { return this._loader?.header?.frames ?? 0; }
	/** Whether the clock runs (false while out of view). */
	get playing() { return !! this._viewer && this._viewer.playing; }
	/** A snapshot of the file, decoding and drawing (see CrbViewer.state). */
	get stats() { const s = this._state(); delete s.header; return s; }
	/** The CrbViewer drawing this player (null until it is in view, and while it is not). */
	get viewer() { return this._viewer; }

	// ---- methods ----

	play() {

		this._wantPlay = true;
		if ( this._viewer && this._inView ) this._viewer.setPlaying( true );
		this._updateUi();

	}

	pause() {

		this._wantPlay = false;
		this._viewer?.setPlaying( false );
		this._updateUi();

	}

	/** Jumps to frame f; resolves once it is on screen (while playing: once the next frame is). */
	seek( f ) {

		f = Math.max( 0, Math.floor( Number( f ) || 0 ) );
		const viewer = this._viewer;
		if ( ! viewer ) {

			this._pendingSeek = f;
			return this._whenFrame( ( shown ) => shown === Math.min( f, this.frames - 1 ) );

		}

		viewer.seek( f );
		if ( viewer.playing ) return this._whenFrame( () => true );
		return viewer.whenFrameShown( viewer.time );

	}

	/** Frames the current frame's content (framing 'whole': the whole animation's box). */
	fit() {

		this._viewer?.fit();

	}

	/** Opens a file: a URL, or a File/Blob (a picker, a drop). `src` is left as it was. */
	load( source ) {

		this._open( source );

	}

	/**
	 * Records one loop (frame 0 to the last, at the current speed) of the canvas as a WebM clip
	 * (MediaRecorder); resolves with the Blob. Waits for the whole file first.
	 */
	async record() {

		const viewer = this._viewer;
		if ( ! viewer ) throw new Error( 'crb-player: nothing to record (not in view)' );
		if ( typeof MediaRecorder === 'undefined' ) throw new Error( 'crb-player: this browser has no MediaRecorder' );
		if ( ! viewer.complete ) throw new Error( 'crb-player: the file is still loading' );
		const type = [ 'video/webm;codecs=vp9', 'video/webm;codecs=vp8', 'video/webm' ].find( ( t ) => MediaRecorder.isTypeSupported( t ) );
		const wasPlaying = this._wantPlay;
		this.pause();
		await this.seek( 0 );
		// The canvas is transparent over the CSS background; a video needs it painted in.
		viewer.setBackground( getComputedStyle( this ).getPropertyValue( '--crb-background' ).trim() || '#000' );
		const stream = viewer.renderer.domElement.captureStream( 60 );
		const recorder = new MediaRecorder( stream, type ? { mimeType: type } : {} );
		const chunks = [];
		recorder.ondataavailable = ( e ) => { if ( e.data.size ) chunks.push( e.data ); };
		const stopped = new Promise( ( resolve ) => { recorder.onstop = resolve; } );
		recorder.start();
		this.play();
		await new Promise( ( resolve ) => this._endWaiters.push( resolve ) );
		// One more animation frame, so the last frame is in the clip.
		await new Promise( ( resolve ) => requestAnimationFrame( () => requestAnimationFrame( resolve ) ) );
		recorder.stop();
		await stopped;
		stream.getTracks().forEach( ( t ) => t.stop() );
		viewer.setBackground( null );
		if ( wasPlaying ) this.play(); else this.pause();
		return new Blob( chunks, { type: recorder.mimeType || 'video/webm' } );

	}

	/** Frees the worker, the WebGL context and every buffer now. The element stays usable: set `src` again. */
	dispose() {

		clearTimeout( this._disposeTimer );
		this._stopLoop();
		this._releaseView();
		this._closeLoader();
		this._intersection.disconnect();
		this._resize.disconnect();
		this._ui?.dispose();
		this._ui = null;

	}

	// ---- custom element lifecycle ----

	connectedCallback() {

		clearTimeout( this._disposeTimer );
		if ( ! this.hasAttribute( 'tabindex' ) ) this.tabIndex = 0; // keyboard control
		this._observe();
		this._showControls();
		if ( ! this._loader && this.src ) this._open( this.src );
		this._updateUi();

	}

	disconnectedCallback() {

		clearTimeout( this._disposeTimer );
		this._disposeTimer = setTimeout( () => this.dispose(), DISPOSE_DELAY_MS );

	}

	attributeChangedCallback( name, old, value ) {

		if ( old === value ) return;
		const viewer = this._viewer;
		switch ( name ) {

			case 'src':
				if ( this.isConnected && value ) this._open( value );
				break;
			case 'loop': viewer?.setLoop( this.loop ); break;
			case 'speed': viewer?.setSpeed( this.speed ); break;
			case 'color': viewer?.setColorMode( this.color ); break;
			case 'framing': case 'follow': viewer?.setFraming( this.framing ); break;
			case 'shading': viewer?.setShading( this.shading ); break;
			case 'controls': this._showControls(); break;
			case 'show-stats': this._ui?.showStats( value !== null ); break;
			case 'poster': this._showPoster(); break;
			case 'path':
				// The path is fixed per object: build the view again on the same decoded file.
				if ( viewer ) {

					this._releaseView();
					this._ensureView();

				}

				break;

		}

		this._updateUi();

	}

	// ---- internals ----

	_observe() {

		if ( ! this._ui ) this._ui = new CrbUi( this.shadowRoot, this );
		this._intersection.observe( this );
		this._resize.observe( this );

	}

	_open( source ) {

		if ( this.isConnected ) this._observe(); // again, after a dispose()
		this._closeLoader();
		this._error = null;
		this._progress = { bytesLoaded: 0, framesReady: 0 };
		this._pendingSeek = null;
		this._savedCamera = null;
		this._wantPlay = this.autoplay;
		this._ui?.clearError();
		this._source = source;
		performance.mark( 'crb-load-start' );
		this._loader = new CrbLoader();
		for ( const [ type, fn ] of Object.entries( this._loaderListeners ) ) this._loader.addEventListener( type, fn );
		// The first frame as the view will want it (CrbObject.wants, assuming the GPU path).
		const gpu = this.getAttribute( 'path' ) !== 'cpu';
		this._loader.load( source, { prefetch: { gpu, cpu: ! gpu, crb: this.color === 'crb', normals: this.shading === 'smooth' }, frameMemory: this.frameMemory * MIB } );
		this._showPoster();
		if ( this._viewer ) this._attachViewer();
		else if ( this._inView ) this._ensureView();

	}

	_closeLoader() {

		if ( ! this._loader ) return;
		for ( const [ type, fn ] of Object.entries( this._loaderListeners ) ) this._loader.removeEventListener( type, fn );
		if ( this._viewer ) this._viewer.unload(); // disposes ours
		else this._loader.dispose();
		this._loader = null;

	}

	_onIntersection( entry ) {

		this._inView = entry.isIntersecting;
		if ( this._inView ) {

			this._ensureView();
			if ( this._viewer && this._wantPlay ) this._viewer.setPlaying( true );
			this._startLoop();

		} else {

			this._hiddenSince = performance.now();
			this._viewer?.setPlaying( false );
			this._stopLoop();
			// Over the budget (a player that came into view took a context meanwhile): give ours back.
			if ( liveViews.size > CrbPlayer.maxContexts ) this._releaseView();

		}

		this._updateUi();

	}

	/** Creates the viewer (and its WebGL context), making room under maxContexts first. */
	async _ensureView() {

		if ( this._viewer || this._creatingView || ! this.isConnected ) return;
		this._creatingView = importView();
		let CrbViewer;
		try {

			( { CrbViewer } = await this._creatingView );

		} catch ( e ) {

			viewModule = null; // a later player may try again
			return this._fail( new Error( 'crb-player: could not load the renderer: ' + e.message ) );

		} finally {

			this._creatingView = null;

		}

		if ( this._viewer || ! this._inView || ! this.isConnected ) return;
		performance.mark( 'crb-view-module-loaded' );
		if ( liveViews.size >= CrbPlayer.maxContexts ) {

			const idle = [ ...liveViews ].filter( ( p ) => ! p._inView ).sort( ( a, b ) => a._hiddenSince - b._hiddenSince );
			idle[ 0 ]?._releaseView();

		}

		let viewer;
		try {

			viewer = new CrbViewer( this._el.view, { gpu: this.getAttribute( 'path' ) !== 'cpu' } );

		} catch ( e ) {

			return this._fail( new Error( 'crb-player: WebGL is not available: ' + e.message ) );

		}

		this._viewer = viewer
			.setOnState( ( state ) => this._onState( state ) )
			.setOnError( ( error ) => this._fail( error ) )
			.setOnFrame( ( frame ) => this._onFrame( frame ) )
			.setOnEnd( ( looped ) => this._onEnd( looped ) );
		liveViews.add( this );
		performance.mark( 'crb-renderer-ready' );
		this._viewer.setLoop( this.loop ).setSpeed( this.speed ).setColorMode( this.color ).setShading( this.shading ).setFraming( this.framing );
		if ( this._loader ) this._attachViewer();
		this._startLoop();

	}

	/** Gives the viewer our loader (it catches up with what arrived) and the playback state. */
	_attachViewer() {

		const viewer = this._viewer;
		viewer.setPlaying( this._wantPlay && this._inView );
		viewer.load( this._loader );
		if ( this._savedCamera ) viewer.setView( this._savedCamera );
		if ( this._pendingSeek !== null ) viewer.seek( this._pendingSeek );
		this._pendingSeek = null;

	}

	/** Frees the WebGL context; the loader (worker, decoded file) stays with the player. */
	_releaseView() {

		const viewer = this._viewer;
		if ( ! viewer ) return;
		this._stopLoop();
		if ( viewer.shownFrame >= 0 ) {

			this._pendingSeek = viewer.shownFrame;
			this._savedCamera = viewer.getView();

		}

		viewer.releaseLoader();
		viewer.dispose();
		this._viewer = null;
		liveViews.delete( this );

	}

	_startLoop() {

		if ( this._raf || ! this._viewer || ! this._inView ) return;
		const tick = ( now ) => {

			this._raf = requestAnimationFrame( tick );
			this._viewer.update( now );

		};

		this._raf = requestAnimationFrame( tick );

	}

	_stopLoop() {

		cancelAnimationFrame( this._raf );
		this._raf = 0;

	}

	/** The viewer's state, or what the loader knows before there is a viewer. */
	_state() {

		if ( this._viewer ) return { ...this._viewer.state(), error: this._error ? this._error.message : null };
		const l = this._loader;
		const h = l?.header ?? null;
		return {
			fileName: this._fileName(), header: h, frames: h ? h.frames : 0, framesReady: l?.framesReady ?? 0,
			frame: - 1, targetFrame: this._pendingSeek ?? - 1, playing: false, speed: this.speed, loop: this.loop,
			colorMode: this.color, shading: this.shading, framing: this.framing, framingUsed: null, follow: this.follow, complete: !! l?.complete,
			bytesLoaded: l?.bytesLoaded ?? 0, bytesTotal: l?.bytesTotal ?? null, fileBytes: l?.complete ? l.bytesLoaded : null,
			compression: null, liveCrb: null, decodeMs: null, fps: 0, path: null, gpuReason: null,
			error: this._error ? this._error.message : null, firstFrameMs: null,
			windowFrames: l?.windowFrames ?? null, heldFrames: l?.heldFrames ?? null, heldMax: l?.heldMax ?? 0,
		};

	}

	_fileName() {

		const s = this._source;
		return s === null ? '' : s instanceof Blob ? ( s.name || 'file' ) : String( s ).split( '?' )[ 0 ].split( '/' ).pop();

	}

	_updateUi() {

		this._ui?.update( this._state() );

	}

	_onState( state ) {

		this._ui?.update( { ...state, error: this._error ? this._error.message : null } );

	}

	/** `progress` whenever bytes or frames grew (both only grow: it never goes backwards). */
	_onProgress() {

		const l = this._loader;
		const p = this._progress;
		if ( l.bytesLoaded <= p.bytesLoaded && l.framesReady <= p.framesReady && ! l.complete ) return;
		this._progress = { bytesLoaded: Math.max( p.bytesLoaded, l.bytesLoaded ), framesReady: Math.max( p.framesReady, l.framesReady ) };
		fire( this, 'progress', { ...this._progress, bytesTotal: l.bytesTotal, frames: l.header?.frames ?? 0, complete: l.complete } );
		if ( ! this._viewer ) this._updateUi(); // else the viewer's state, which follows the loader too

	}

	_onFrame( frame ) {

		if ( frame >= 0 ) this._el.poster.hidden = true;
		this._frameWaiters = this._frameWaiters.filter( ( w ) => ! w( frame ) );
		fire( this, 'frame', { frame } );

	}

	_whenFrame( test ) {

		return new Promise( ( resolve ) => this._frameWaiters.push( ( f ) => test( f ) && ( resolve(), true ) ) );

	}

	_onEnd( looped ) {

		const waiters = this._endWaiters;
		this._endWaiters = [];
		for ( const resolve of waiters ) resolve();
		if ( looped ) return;
		this._wantPlay = false;
		fire( this, 'ended', { frame: this.frames - 1 } );

	}

	_fail( error ) {

		if ( this._error ) return; // the first error is the cause; later ones echo it
		this._error = error;
		const type = CrbLoader.errorType( error );
		this._ui?.showError( error, type );
		this._endWaiters.splice( 0 ).forEach( ( resolve ) => resolve() );
		fire( this, 'error', { type, message: error.message } );

	}

	_showControls() {

		for ( const el of this._el.controls ) el.hidden = ! this.controls;
		if ( ! this.controls ) this.shadowRoot.getElementById( 'options' ).hidden = true;

	}

	_showPoster() {

		const img = this._el.poster;
		if ( this.poster ) img.src = new URL( this.poster, document.baseURI ).href;
		img.hidden = ! this.poster || ( this._viewer?.shownFrame ?? - 1 ) >= 0;

	}

}

export { CrbPlayer };
