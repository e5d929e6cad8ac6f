/**
 * crb-viewer.js: renderer, camera, orbit controls and the playback clock for one `.crb` at a
 * time. Decoding happens in CrbLoader's worker; drawing in CrbObject. `<crb-player>`
 * (crb-player-element.js) is its user.
 *
 *     const viewer = new CrbViewer( container )
 *         .setOnState( ( state ) => ui.update( state ) )
 *         .setOnError( ( error ) => ui.showError( error ) )
 *         .setOnFrame( ( f ) => … )              // frame f is on screen
 *         .setOnEnd( ( looped ) => … );          // playback reached the last frame
 *     viewer.load( new CrbLoader().load( '/data/demo.crb' ) );   // it catches up with what arrived
 *     viewer.setPlaying( true ).setSpeed( 2 ).setLoop( true ).setColorMode( 'crb' ).setShading( 'flat' );
 *     viewer.seek( 40 );
 *     viewer.fit();                             // frame what the current frame shows
 *     viewer.update( now );                     // once per animation frame (renders)
 *     viewer.dispose();                         // frees the WebGL context too
 *
 * Playback starts when the first frame block (one frame, in files from `crb encode`) has
 * arrived: the clock never runs past the frames decoded so far (it waits while the rest
 * streams in).
 *
 * The camera (`setFraming( mode )`): 'whole' frames the header's box (the whole animation) and
 * never moves; 'first' frames the first frame's content and never moves (a walker walks out
 * of it); 'follow' frames the first frame and then follows the content smoothly, keeping its
 * box in view; 'auto' (the default) is 'whole' when the whole animation's box is at most
 * WHOLE_RATIO times frame 0's (diagonals), else 'follow'. The user's orbit, zoom and pan are
 * kept: following moves camera and target together and scales their distance.
 */
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { CrbLayout } from './crb-layout.js';
import { CrbObject } from './crb-object.js';

/** Cap on devicePixelRatio: phones report 3+, which costs 2× the fill for little gain. */
const MAX_PIXEL_RATIO = 2;
/** The view direction the camera frames content from (slightly above and to the right). */
const VIEW_DIRECTION = new THREE.Vector3( 0.35, 0.3, 1 ).normalize();
const LOADER_EVENTS = [ 'progress', 'header', 'frames', 'complete', 'error' ];
/** The camera framings setFraming() takes. */
const FRAMINGS = [ 'auto', 'whole', 'first', 'follow' ];
/**
 * 'auto' frames the whole animation statically while its box's diagonal is at most this many
 * times frame 0's: frame 0's content (its bounding sphere) then still spans at least half the
 * view's width or height, a quarter of its area, which a still camera is worth (a splash in a
 * tank, a figure turning on the spot). Past it the content would be small: the camera
 * follows instead.
 */
const WHOLE_RATIO = 2;
/**
 * Following: the followed centre's error is a critically damped spring of this rate (1/s):
 * after a change of the content's velocity Δv it peaks at Δv/(ωe) and is down to 10 % in
 * about 0.4 s (1 % in 0.65 s). Higher follows more tightly, lower smooths more.
 */
const FOLLOW_OMEGA = 10;
/** The distance grows at once when the content needs it and comes back in on a slower spring (1/s). */
const ZOOM_IN_OMEGA = 3;
/** Content time (s) a follow glides over between two frames shown; a longer jump (a seek) cuts. */
const FOLLOW_MAX_STEP_S = 0.25;

class CrbViewer {

	/**
	 * @param {HTMLElement} container the element the canvas fills
	 * @param {{gpu?: boolean, warmUp?: boolean}} [options] gpu: false forces the CPU fallback
	 *   path; warmUp: false skips compiling the shaders before the file's header arrives
	 */
	constructor( container, options = {} ) {

		this._container = container;
		this._options = options;
		this._onState = () => {};
		this._onError = () => {};
		this._onFrame = () => {};
		this._onEnd = () => {};
		// Transparent: the background is the container's (a CSS custom property of the player).
		this.renderer = new THREE.WebGLRenderer( { antialias: true, alpha: true, powerPreference: 'high-performance' } );
		this.renderer.setPixelRatio( Math.min( window.devicePixelRatio || 1, MAX_PIXEL_RATIO ) );
		this.renderer.setClearColor( 0x000000, 0 );
		container.appendChild( this.renderer.domElement );
		this.scene = new THREE.Scene();
		this.camera = new THREE.PerspectiveCamera( 45, 1, 0.01, 1000 );
		this.camera.position.set( 0, 0, 3 );
		this.controls = new OrbitControls( this.camera, this.renderer.domElement );
		this.controls.enableDamping = true;
		this.scene.add( new THREE.HemisphereLight( 0xf0f4ff, 0x404040, 1.6 ) );
		const sun = new THREE.DirectionalLight( 0xffffff, 2.2 );
		sun.position.set( 1, 2, 1.5 );
		this.camera.add( sun ); // a headlight: the lit side follows the view
		this.scene.add( this.camera );

		this.loader = null;
		this.crbObject = null;
		this.header = null;
		this._resetPlayback();
		this.playing = true;
		this.speed = 1;
		this.loop = true;
		this.colorMode = 'original';
		this.shading = 'smooth';
		this.framing = 'auto';
		this._autoFraming = null; // what 'auto' chose for this file: 'whole' or 'follow'
		this._keepView = false;
		this._dirty = true;
		this._bounds = new THREE.Box3();
		this._followState = null;
		this._loaderListeners = [];
		this._lastNow = null;
		this._fps = 0;
		this._fpsFrames = 0;
		this._fpsSince = null;
		this.resize();
		// Without KHR_parallel_shader_compile (SwiftShader, some phones) this blocks the main
		// thread, but while the worker starts and parses: measured 550 vs 720 ms to the first
		// frame of the demo (median of 9 each, headless Chromium, loaded 2-core machine).
		if ( options.warmUp !== false ) this._warmUp();

	}

	setOnState( fn ) { this._onState = fn; return this; }
	setOnError( fn ) { this._onError = fn; return this; }
	setOnFrame( fn ) { this._onFrame = fn; return this; }
	setOnEnd( fn ) { this._onEnd = fn; return this; }

	/**
	 * Shows the file a CrbLoader is streaming (started already; what it received so far is
	 * picked up). Replaces the current file; the loader is the viewer's to dispose from now on
	 * (see releaseLoader). The viewer does not import the loader: `<crb-player>` owns loading, so
	 * the package's renderer chunk and its entry share no module. Chainable.
	 */
	load( loader ) {

		this._unload();
		this._resetPlayback();
		this._keepView = false; // setView() after load() keeps a view
		const src = loader.source;
		this.fileName = src instanceof Blob ? ( src.name || 'file' ) : String( src ).split( '?' )[ 0 ].split( '/' ).pop();
		this.loader = loader;
		const on = {
			progress: ( { detail } ) => {

				this.bytesLoaded = detail.loaded;
				this.bytesTotal = detail.total;
				this._emit();

			},
			header: ( { detail } ) => this._onHeader( detail.header, detail.staticData ),
			frames: ( { detail } ) => {

				this.framesReady = detail.framesReady;
				// The first frame: ask at once rather than at the next animation frame.
				if ( this.shownFrame < 0 ) this._wantFrame( this._targetFrame() );
				this._emit();

			},
			complete: ( { detail } ) => {

				this.complete = true;
				this.fileBytes = detail.bytes;
				this._emit();

			},
			error: ( { detail } ) => this._fail( detail.error ),
		};
		for ( const type of LOADER_EVENTS ) loader.addEventListener( type, on[ type ] );
		this._loaderListeners = LOADER_EVENTS.map( ( type ) => [ type, on[ type ] ] );
		// Catch up with what the loader received before we listened.
		this.bytesLoaded = loader.bytesLoaded;
		this.bytesTotal = loader.bytesTotal;
		if ( loader.header ) this._onHeader( loader.header, loader.staticData );
		this.framesReady = loader.framesReady;
		if ( loader.complete ) {

			this.complete = true;
			this.fileBytes = loader.bytesLoaded;

		}

		if ( loader.error ) this._fail( loader.error );
		this._emit();
		return this;

	}

	setPlaying( playing ) {

		this.playing = !! playing;
		this._endPending = false;
		if ( this.playing && this.header && this.loadError === null && ! this.loop && this.time >= this.header.frames - 1 ) this.time = 0;
		this._emit();
		return this;

	}

	setSpeed( speed ) { this.speed = Number( speed ) || 1; this._emit(); return this; }
	setLoop( loop ) { this.loop = !! loop; this._emit(); return this; }

	setColorMode( mode ) {

		this.colorMode = mode;
		if ( this.crbObject ) {

			this.crbObject.setColorMode( mode );
			this._dirty = true;
			this._refetch(); // 'crb' needs the frame's live CRBs

		}

		this._emit();
		return this;

	}

	/**
	 * Asks again for the frame on screen, as the object now wants more of it. A request
	 * already on its way was made for the old wants; the generation tells its answer to ask again.
	 */
	_refetch() {

		this._wantGeneration ++;
		this._shownFrame = - 1;
		if ( this.header && this.framesReady > 0 ) this._wantFrame( this._targetFrame() );

	}

	/** 'smooth' or 'flat' shading of meshes. Chainable. */
	setShading( shading ) {

		this.shading = shading;
		if ( this.crbObject ) {

			this.crbObject.setShading( shading );
			this._dirty = true;
			this._refetch(); // smooth needs the frame's normals

		}

		this._emit();
		return this;

	}

	/**
	 * How the camera frames the content: 'auto' (default), 'whole', 'first' or 'follow' (see the
	 * file's comment); anything else is 'auto'. A change of the framing in use re-frames (fit()).
	 * Chainable.
	 */
	setFraming( framing ) {

		const before = this.framingUsed();
		this.framing = FRAMINGS.includes( framing ) ? framing : 'auto';
		if ( this.framingUsed() !== before ) {

			this._followState = null;
			this.fit();

		}

		this._emit();
		return this;

	}

	/** The old switch: true is setFraming( 'follow' ), false the default ('auto'). Chainable. */
	setFollow( follow ) {

		return this.setFraming( follow ? 'follow' : 'auto' );

	}

	/** The framing in use: 'whole', 'first' or 'follow' ('auto' resolved; null before a header). */
	framingUsed() {

		if ( this.framing !== 'auto' ) return this.framing;
		return this._autoFraming;

	}

	/** Whether the camera follows the content now (framing 'follow', or 'auto' that chose it). */
	get follow() {

		return this.framingUsed() === 'follow';

	}

	/**
	 * Frames the content: the current frame's (or, framing 'whole', the whole animation's
	 * box): the camera looks at its centre from VIEW_DIRECTION (or, once the user has turned
	 * the view, from where it looks now), at the distance its bounding sphere fills the view.
	 * Chainable.
	 */
	fit( keepDirection = true ) {

		if ( ! this.crbObject || this.shownFrame < 0 ) return this;
		const box = this.framingUsed() === 'whole' ? this._wholeBox( this._bounds ) : this.crbObject.currentBounds( this._bounds );
		if ( box.isEmpty() ) return this;
		const dir = keepDirection ? this.camera.position.clone().sub( this.controls.target ).normalize() : VIEW_DIRECTION.clone();
		this._frameSphere( box.getBoundingSphere( new THREE.Sphere() ), dir );
		this._followState = null;
		this.controls.update();
		this._dirty = true;
		return this;

	}

	/**
	 * Jumps to frame f, clamped to the frames decoded so far (before any: kept, and shown once
	 * it has arrived). Chainable.
	 */
	seek( f ) {

		const last = this.framesReady > 0 ? this.framesReady - 1 : this.header ? this.header.frames - 1 : Infinity;
		this.time = Math.max( 0, Math.min( Math.floor( f ), last ) );
		if ( this.framesReady > 0 ) this._wantFrame( this.time );
		this._emit();
		return this;

	}

	/** Closes the file (its worker too). Chainable. */
	unload() {

		this._unload();
		this._resetPlayback();
		this._dirty = true; // clear the picture
		this._emit();
		return this;

	}

	/** The camera: {position, target} arrays, for setView(). */
	getView() {

		return { position: this.camera.position.toArray(), target: this.controls.target.toArray() };

	}

	/** Puts the camera back where getView() saw it; the first frame then keeps it. Chainable. */
	setView( view ) {

		this.camera.position.fromArray( view.position );
		this.controls.target.fromArray( view.target );
		this._keepView = true;
		this._followState = null;
		this._setClipPlanes( this.camera.position.distanceTo( this.controls.target ) );
		this.controls.update();
		this._dirty = true;
		return this;

	}

	/**
	 * Paints the background (a CSS colour) instead of leaving the canvas transparent over the
	 * page; null to go back. For video capture. Chainable.
	 */
	setBackground( color ) {

		if ( color === null ) this.renderer.setClearColor( 0x000000, 0 );
		else this.renderer.setClearColor( new THREE.Color( color ), 1 );
		this._dirty = true;
		return this;

	}

	/** Resolves once frame f is shown (applied and rendered). */
	whenFrameShown( f ) {

		return new Promise( ( resolve ) => {

			const check = () => ( this.shownFrame === f && this._renderedShown ? resolve() : requestAnimationFrame( check ) );
			check();

		} );

	}

	/**
	 * Call once per animation frame: advances the clock, fetches frames, and renders when the
	 * picture changed (a new frame, the camera, a setting): a paused player draws nothing.
	 */
	update( now ) {

		const dt = this._lastNow === null ? 0 : Math.min( 0.25, ( now - this._lastNow ) / 1000 );
		this._lastNow = now;
		if ( this.header && this.framesReady > 0 && this.playing ) {

			const frames = this.header.frames;
			let t = this.time + dt * this.speed * this.header.frameRate;
			if ( t >= frames ) {

				if ( this.loop && this.framesReady === frames ) {

					t %= frames;
					this._onEnd( true );

				} else {

					t = frames - 1;
					if ( this.framesReady === frames ) {

						this.playing = false;
						this._endPending = true; // told once the last frame is on screen

					}

				}

			}

			// Streaming: wait at the last frame that has arrived. (Only then: clamped to the last
			// frame, the clock could not pass the end in steps under a frame, as at 60 Hz.)
			this.time = this.framesReady < frames ? Math.min( t, this.framesReady - 1 ) : t;

		}

		if ( this.header && this.framesReady > 0 ) this._wantFrame( this._targetFrame() );
		if ( this.follow ) this._followContent();
		if ( this.controls.update() ) this._dirty = true;
		this._countFps( now, this._dirty );
		if ( ! this._dirty ) {

			// The last frame may have been drawn before the clock ran out: told now.
			this._tellEnd();
			return this._emitSoon( now );

		}

		this._dirty = false;
		if ( this.shownFrame >= 0 && ! this._renderedShown && this.firstFrameMs === null ) performance.mark( 'crb-first-render-start' );
		this.renderer.render( this.scene, this.camera );
		if ( this.shownFrame >= 0 && ! this._renderedShown ) {

			this._renderedShown = true;
			if ( this.firstFrameMs === null ) {

				this.firstFrameMs = performance.now();
				performance.mark( 'crb-first-frame-rendered' );
				this._dropStandIn(); // the real materials hold the programs now

			}

			this._onFrame( this.shownFrame );

		}

		this._tellEnd();
		this._emitSoon( now );

	}

	/** Calls onEnd( false ) once the last frame is on screen after playback ran out. */
	_tellEnd() {

		if ( this._endPending && this._renderedShown && this.shownFrame === this.header.frames - 1 ) {

			this._endPending = false;
			this._onEnd( false );

		}

	}

	/** Redraws at the next update() (for changes update() cannot see). Chainable. */
	invalidate() {

		this._dirty = true;
		return this;

	}

	/** The state every 200 ms (fps, decode times), besides the emits on each change. */
	_emitSoon( now ) {

		if ( now - this._lastEmit > 200 ) this._emit();

	}

	resize() {

		const w = this._container.clientWidth || 300;
		const h = this._container.clientHeight || 150;
		this.renderer.setSize( w, h );
		this.camera.aspect = w / Math.max( 1, h );
		this.camera.updateProjectionMatrix();
		this._dirty = true;
		return this;

	}

	/** Positions the picture shows now, nodes×3 (see CrbObject.currentPositions). */
	currentPositions() {

		return this.crbObject ? this.crbObject.currentPositions() : null;

	}

	/** A snapshot of everything the UI and tests show. */
	state() {

		const h = this.header;
		const fileBytes = this.fileBytes ?? this.bytesTotal ?? this.bytesLoaded;
		return {
			fileName: this.fileName,
			header: h,
			frames: h ? h.frames : 0,
			framesReady: this.framesReady,
			frame: this.shownFrame,
			targetFrame: h && this.framesReady > 0 ? this._targetFrame() : - 1,
			playing: this.playing,
			speed: this.speed,
			loop: this.loop,
			colorMode: this.colorMode,
			shading: this.shading,
			framing: this.framing,
			framingUsed: this.framingUsed(),
			follow: this.follow,
			complete: this.complete,
			bytesLoaded: this.bytesLoaded,
			bytesTotal: this.bytesTotal,
			fileBytes,
			compression: h && fileBytes ? ( h.frames * h.nodes * 12 ) / fileBytes : null,
			liveCrb: this.liveCrb,
			decodeMs: this.decodeMs,
			fps: this._fps,
			path: this.crbObject ? ( this.crbObject.useGpu ? 'gpu' : 'cpu' ) : null,
			gpuReason: this.crbObject ? this.crbObject.gpuReason : null,
			error: this.loadError ? this.loadError.message : null,
			firstFrameMs: this.firstFrameMs,
			windowFrames: this.loader?.windowFrames ?? null,
			heldFrames: this.loader?.heldFrames ?? null,
			heldMax: this.loader?.heldMax ?? 0,
		};

	}

	/**
	 * Hands the loader (its worker and the decoded file) to the caller, who may give it to
	 * another viewer: `dispose()` then leaves it running. Returns it (null without one).
	 */
	releaseLoader() {

		const loader = this.loader;
		if ( loader ) for ( const [ type, fn ] of this._loaderListeners ) loader.removeEventListener( type, fn );
		this._loaderListeners = [];
		this.loader = null;
		return loader;

	}

	/** Frees the worker, GPU resources, the WebGL context and the canvas. */
	dispose() {

		this._unload();
		this._dropStandIn();
		this.controls.dispose();
		this.renderer.dispose();
		// Browsers cap live WebGL contexts (16 in Chromium); losing ours frees the slot now
		// rather than at garbage collection.
		this.renderer.forceContextLoss();
		this.renderer.domElement.remove();

	}

	/**
	 * Compiles the shader programs a file will need while its first bytes are still on their
	 * way: a three-node stand-in with the same materials (mesh and points, this path) goes
	 * through compileAsync, which uses KHR_parallel_shader_compile where there is one. The
	 * stand-in is kept until the real object exists, so three keeps the programs cached.
	 */
	_warmUp() {

		const header = { nodes: 3, frames: 1, rbCount: 1, crbCount: 1, unCount: 1, bboxMin: [ 0, 0, 0 ], bboxMax: [ 1, 1, 1 ] };
		const staticData = {
			positions: new Float32Array( [ 0, 0, 0, 1, 0, 0, 0, 1, 0 ] ), nodeRb: new Uint32Array( [ 0, 0, CrbLayout.NO_RB ] ),
			unNodes: new Uint32Array( [ 2 ] ), slot: new Float32Array( [ 0, 0, - 1 ] ), faces: new Uint32Array( [ 0, 1, 1 ] ), colors: null,
			rbBounds: new Float32Array( [ 0, 0, 0, 1, 1, 0 ] ), normals: new Float32Array( [ 0, 0, 1, 0, 0, 1, 0, 0, 1 ] ),
			normSlot: new Float32Array( [ 0, 0, 0 ] ), normCount: 3,
		};
		const caps = this.renderer.capabilities;
		const standIn = new CrbObject( header, staticData, { gpu: this._options.gpu !== false, maxTextureSize: caps.maxTextureSize, vertexTextures: caps.maxVertexTextures > 0 } );
		standIn.object.visible = true;
		const scene = new THREE.Scene();
		scene.add( ...this.scene.children.filter( ( c ) => c.isLight ).map( ( l ) => l.clone() ), standIn.object );
		this._standIn = standIn;
		// The camera carries the headlight; compile with the same light set as the real scene.
		const camera = this.camera.clone();
		scene.add( camera );
		this.renderer.compileAsync( scene, camera ).catch( () => {} );

	}

	_dropStandIn() {

		if ( this._standIn ) {

			this._standIn.dispose();
			this._standIn = null;

		}

	}

	_resetPlayback() {

		this.time = 0;
		this.framesReady = 0;
		this.shownFrame = - 1;
		this._shownFrame = - 1;
		this._renderedShown = false;
		this._inFlight = null;
		this._queued = null;
		this._endPending = false;
		this._requestsFailed = false;
		this._wantGeneration = 0;
		this.complete = false;
		this.bytesLoaded = 0;
		this.bytesTotal = null;
		this.fileBytes = null;
		this.liveCrb = null;
		this.decodeMs = null;
		this.loadError = null;
		this.firstFrameMs = null;
		this._lastEmit = 0;

	}

	_unload() {

		const loader = this.releaseLoader();
		if ( loader ) loader.dispose();
		if ( this.crbObject ) {

			this.scene.remove( this.crbObject.object );
			this.crbObject.dispose();

		}

		this.crbObject = null;
		this.header = null;
		this._autoFraming = null;
		this._followState = null;

	}

	_targetFrame() {

		return Math.max( 0, Math.min( Math.floor( this.time ), this.framesReady - 1 ) );

	}

	_onHeader( header, staticData ) {

		performance.mark( 'crb-header' );
		this.header = header;
		// Frame 0's box: the reference positions are the frame-0 positions (SPEC §1), so it is
		// known before any frame is decoded, the same on either path.
		const first = new THREE.Box3();
		const p = staticData.positions, v = new THREE.Vector3();
		for ( let i = 0; i + 2 < p.length; i += 3 ) first.expandByPoint( v.set( p[ i ], p[ i + 1 ], p[ i + 2 ] ) );
		const whole = this._wholeBox( new THREE.Box3() );
		const diag = ( b ) => ( b.isEmpty() ? 0 : b.min.distanceTo( b.max ) );
		this._autoFraming = diag( whole ) <= WHOLE_RATIO * diag( first ) ? 'whole' : 'follow';
		const caps = this.renderer.capabilities;
		this.crbObject = new CrbObject( header, staticData, {
			gpu: this._options.gpu !== false,
			maxTextureSize: caps.maxTextureSize,
			vertexTextures: caps.maxVertexTextures > 0,
		} );
		this.crbObject.setColorMode( this.colorMode ).setShading( this.shading );
		this.scene.add( this.crbObject.object );
		// Until the first frame is in (fit() frames it then, to the same view for frame 0).
		this._frameSphere( ( this.framingUsed() === 'whole' || first.isEmpty() ? whole : first ).getBoundingSphere( new THREE.Sphere() ), VIEW_DIRECTION );
		this.controls.update();
		if ( this.framesReady > 0 ) this._wantFrame( this._targetFrame() );
		this._emit();

	}

	/**
	 * The header's box (the input over all frames) grown by the file's ε, which the decoded
	 * positions are within: it holds every frame.
	 */
	_wholeBox( box ) {

		const h = this.header;
		box.min.fromArray( h.bboxMin );
		box.max.fromArray( h.bboxMax );
		return box.isEmpty() ? box : box.expandByScalar( h.eps || 0 );

	}

	/** The camera distance at which a sphere of `radius` around the target fills the view. */
	_fitDistance( radius ) {

		const fov = THREE.MathUtils.degToRad( this.camera.fov );
		const fit = Math.min( fov, 2 * Math.atan( Math.tan( fov / 2 ) * this.camera.aspect ) );
		return Math.max( radius, 1e-6 ) / Math.sin( fit / 2 ) * 1.05;

	}

	/** Puts the target at the sphere's centre and the camera along `dir` at its fit distance. */
	_frameSphere( sphere, dir ) {

		const dist = this._fitDistance( sphere.radius );
		this.controls.target.copy( sphere.center );
		this.camera.position.copy( sphere.center ).addScaledVector( dir, dist );
		this._setClipPlanes( dist );

	}

	/** Near and far planes for a camera `dist` from its target, with the whole animation in range. */
	_setClipPlanes( dist ) {

		const h = this.header;
		const diag = h ? Math.hypot( h.bboxMax[ 0 ] - h.bboxMin[ 0 ], h.bboxMax[ 1 ] - h.bboxMin[ 1 ], h.bboxMax[ 2 ] - h.bboxMin[ 2 ] ) : dist;
		this.camera.near = dist / 100;
		this.camera.far = dist * 4 + diag * 2;
		this.camera.updateProjectionMatrix();

	}

	/**
	 * Framing 'follow', once per update(); it acts when a new frame is shown, so camera and
	 * content move together (the content does not judder on screen between frames), and in
	 * the content's time (frame numbers over the file's frame rate): the view at a frame
	 * depends on the frames shown before it, not on the display's frame rate or the speed.
	 *
	 * The followed centre `x` tracks the content's box centre `c`: between two frames shown
	 * one after the other (or a few frames apart), `c` is taken to move at the steady velocity
	 * `w` that joins them, and the error `e = x − c` obeys the critically damped
	 * e'' = −ω²e − 2ωe', solved exactly over the frames' time: a steady motion is followed
	 * without lag, a constant acceleration a trails by a/ω², a change of velocity (a landing)
	 * is taken up smoothly, to 10 % in about 0.4 s (ω = FOLLOW_OMEGA). The distance
	 * `d` is never less than the one at which a sphere about `x` that holds the content's
	 * bounding sphere fits the view, so the content stays in view however far `x` trails; it
	 * grows at once and comes back in on a slower spring (ZOOM_IN_OMEGA), which keeps it from
	 * pumping. Camera and target move by x's step and their distance scales with d: the
	 * user's orbit, pan and zoom stay as they are. On a jump (backwards, as the loop does, or
	 * more than FOLLOW_MAX_STEP_S ahead: a seek) it cuts to the content.
	 */
	_followContent() {

		if ( ! this.crbObject || this.shownFrame < 0 ) return;
		const s = this._followState;
		if ( s !== null && s.frame === this.shownFrame ) return;
		const box = this.crbObject.currentBounds( this._bounds );
		if ( box.isEmpty() ) return;
		const centre = box.getCenter( new THREE.Vector3() );
		const radius = box.min.distanceTo( box.max ) / 2;
		if ( s === null ) {

			this._followState = { frame: this.shownFrame, centre, x: centre.clone(), u: new THREE.Vector3(), d: this._fitDistance( radius ), dv: 0 };
			return;

		}

		// In the content's time: the view at a frame does not depend on the speed or the display.
		const rate = this.header.frameRate;
		const step = this.shownFrame - s.frame;
		const before = s.x.clone();
		let d = s.d, dv = s.dv;
		if ( step > 0 && step <= Math.max( 1, rate * FOLLOW_MAX_STEP_S ) ) {

			const dt = step / rate;
			const w = centre.clone().sub( s.centre ).divideScalar( dt );
			for ( let k = 0; k < 3; k ++ ) {

				const c0 = s.centre.getComponent( k ), c1 = centre.getComponent( k ), vw = w.getComponent( k );
				const [ e, de ] = dampStep( s.x.getComponent( k ) - c0, s.u.getComponent( k ) - vw, 0, FOLLOW_OMEGA, dt );
				s.x.setComponent( k, c1 + e );
				s.u.setComponent( k, vw + de );

			}

			const need = this._fitDistance( radius + s.x.distanceTo( centre ) );
			[ d, dv ] = dampStep( d, dv, need, ZOOM_IN_OMEGA, dt );
			if ( d < need ) [ d, dv ] = [ need, 0 ];

		} else {

			s.x.copy( centre );
			s.u.set( 0, 0, 0 );
			[ d, dv ] = [ this._fitDistance( radius ), 0 ];

		}

		// Camera and target move by the centre's step (the user's pan stays); their distance
		// scales with d (the user's zoom stays).
		const offset = this.camera.position.clone().sub( this.controls.target ).multiplyScalar( d / s.d );
		this.controls.target.add( s.x.clone().sub( before ) );
		this.camera.position.copy( this.controls.target ).add( offset );
		this._setClipPlanes( offset.length() );
		this._dirty = true;
		Object.assign( s, { frame: this.shownFrame, centre, d, dv } );

	}

	/** Asks the worker for frame f unless it is shown or on its way; one request at a time. */
	_wantFrame( f ) {

		if ( ! this.crbObject || this._requestsFailed ) return;
		if ( this._inFlight !== null ) {

			if ( this._inFlight !== f ) this._queued = f;
			return;

		}

		if ( f === this._shownFrame ) return;
		const loader = this.loader;
		const generation = this._wantGeneration;
		const wants = this.crbObject.wants();
		// The worker decodes the first frame unasked (CrbLoader.load's `prefetch`): no round trip.
		const prefetched = loader.takePrefetched( f, wants );
		if ( prefetched ) return this._onFrameMessage( prefetched, generation );
		this._inFlight = f;
		loader.requestFrame( f, wants ).then( ( frame ) => {

			if ( loader !== this.loader ) return; // an answer about the previous file
			this._inFlight = null;
			this._onFrameMessage( frame, generation );

		}, ( error ) => {

			if ( loader !== this.loader ) return; // the previous file's loader was disposed
			this._inFlight = null;
			this._requestsFailed = true; // the decoder is dead (e.g. corrupt data): stop asking
			this._fail( error );

		} );

	}

	/** Shows a frame message from the worker, then asks for the next frame if one is waiting. */
	_onFrameMessage( frame, generation ) {

		if ( ! this.crbObject ) return;
		const first = this.shownFrame < 0;
		if ( first ) performance.mark( 'crb-first-frame-decoded' );
		const previous = this.crbObject.applyFrame( frame );
		if ( previous ) this.loader.recycle( previous );
		this._shownFrame = generation === this._wantGeneration ? frame.frame : - 1;
		this.shownFrame = frame.frame;
		this._renderedShown = false;
		this._dirty = true;
		if ( first && ! this._keepView ) this.fit( false );
		this.decodeMs = this.decodeMs === null ? frame.decodeMs : this.decodeMs * 0.9 + frame.decodeMs * 0.1;
		if ( frame.rbCrb ) this.liveCrb = frame.liveCrb;
		const next = this._queued ?? ( this._shownFrame < 0 ? this._targetFrame() : null );
		this._queued = null;
		if ( next !== null && next !== this._shownFrame ) this._wantFrame( next );

	}

	_fail( error ) {

		// The first error is the cause; later ones (requests to a dead decoder) only echo it.
		if ( this.loadError !== null ) return;
		this.loadError = error;
		this._onError( error );
		this._emit();

	}

	/** Frames drawn per second, over half-second windows (0 while nothing changes). */
	_countFps( now, drawn ) {

		if ( this._fpsSince === null ) this._fpsSince = now;
		if ( drawn ) this._fpsFrames ++;
		if ( now - this._fpsSince >= 500 ) {

			this._fps = this._fpsFrames * 1000 / ( now - this._fpsSince );
			this._fpsFrames = 0;
			this._fpsSince = now;

		}

	}

	_emit() {

		this._lastEmit = this._lastNow ?? 0;
		this._onState( this.state() );

	}

}

/**
 * One step of dt of a critically damped spring (rate omega) at `x` moving at `u`, pulled to a
 * fixed `goal`: the exact solution, (x − goal)(t) = (y₀ + (u₀ + ω y₀) t) e^(−ωt). [x, u].
 */
function dampStep( x, u, goal, omega, dt ) {

	const y = x - goal;
	const e = Math.exp( - omega * dt );
	const k = ( u + omega * y ) * dt;
	return [ goal + ( y + k ) * e, ( u - omega * k ) * e ];

}

export { CrbViewer };
