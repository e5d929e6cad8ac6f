/**
 * crb-ui.js: binds the page's controls (index.html) to a CrbViewer, and shows its state:
 * frame counter, timeline (with the streamed-in part shaded), progress, stats, messages.
 * Also the ways in: file picker and drag and drop.
 *
 *     const ui = new CrbUi( document, viewer ).setOnOpen( ( file ) => viewer.load( file ) );
 *     viewer.setOnState( ( s ) => ui.update( s ) ).setOnError( ( e ) => ui.showError( e ) );
 *     ui.dispose();
 */
const fmtBytes = ( n ) => ( n >= 1 << 20 ? ( n / ( 1 << 20 ) ).toFixed( 2 ) + ' MiB' : n >= 1024 ? ( n / 1024 ).toFixed( 1 ) + ' KiB' : n + ' B' );

class CrbUi {

	constructor( doc, viewer ) {

		this._doc = doc;
		this._viewer = viewer;
		this._onOpen = () => {};
		this._scrubbing = false;
		this._seeking = false;
		this._listeners = [];
		const $ = ( id ) => doc.getElementById( id );
		this.el = {
			play: $( 'play-button' ), timeline: $( 'timeline' ), frameLabel: $( 'frame-label' ),
			speed: $( 'speed' ), loop: $( 'loop' ), colorMode: $( 'color-mode' ),
			open: $( 'open-button' ), fileInput: $( 'file-input' ), fileName: $( 'file-name' ),
			statsButton: $( 'stats-button' ), stats: $( 'stats' ),
			progress: $( 'progress' ), progressBar: $( 'progress-bar' ), progressLabel: $( 'progress-label' ),
			message: $( 'message' ), drop: $( 'drop-overlay' ),
		};
		const e = this.el;
		this._on( e.play, 'click', () => viewer.setPlaying( ! viewer.playing ) );
		this._on( e.timeline, 'pointerdown', () => { this._scrubbing = true; } );
		this._on( e.timeline, 'touchstart', () => { this._scrubbing = true; }, { passive: true } );
		this._on( doc, 'pointerup', () => { this._scrubbing = false; } );
		this._on( doc, 'touchend', () => { this._scrubbing = false; } );
		this._on( e.timeline, 'change', () => { this._scrubbing = false; } );
		this._on( e.timeline, 'input', () => {

			// Read first: setPlaying() re-renders the controls, timeline included.
			const f = Number( e.timeline.value );
			this._seeking = true;
			viewer.setPlaying( false ).seek( f );
			this._seeking = false;

		} );
		this._on( e.speed, 'change', () => viewer.setSpeed( Number( e.speed.value ) ) );
		this._on( e.loop, 'change', () => viewer.setLoop( e.loop.checked ) );
		this._on( e.colorMode, 'change', () => viewer.setColorMode( e.colorMode.value ) );
		this._on( e.open, 'click', () => e.fileInput.click() );
		this._on( e.fileInput, 'change', () => {

			const file = e.fileInput.files[ 0 ];
			if ( file ) this._open( file );
			e.fileInput.value = '';

		} );
		this._on( e.statsButton, 'click', () => {

			e.stats.hidden = ! e.stats.hidden;
			e.statsButton.setAttribute( 'aria-expanded', String( ! e.stats.hidden ) );

		} );
		// Keyboard: space plays/pauses, arrows step a frame (the timeline, when focused, takes its
		// own arrow keys).
		this._on( doc, 'keydown', ( ev ) => {

			const tag = ev.target && ev.target.tagName;
			if ( tag === 'INPUT' || tag === 'SELECT' || tag === 'BUTTON' && ev.key === ' ' ) return;
			if ( ev.key === ' ' ) {

				ev.preventDefault();
				viewer.setPlaying( ! viewer.playing );

			} else if ( ev.key === 'ArrowRight' || ev.key === 'ArrowLeft' ) {

				ev.preventDefault();
				const s = viewer.state();
				viewer.setPlaying( false ).seek( Math.max( 0, s.targetFrame ) + ( ev.key === 'ArrowRight' ? 1 : - 1 ) );

			}

		} );
		// Drag and drop anywhere on the page.
		let depth = 0;
		this._on( doc, 'dragenter', ( ev ) => { ev.preventDefault(); depth ++; e.drop.hidden = false; } );
		this._on( doc, 'dragover', ( ev ) => { ev.preventDefault(); } );
		this._on( doc, 'dragleave', () => { if ( -- depth <= 0 ) { depth = 0; e.drop.hidden = true; } } );
		this._on( doc, 'drop', ( ev ) => {

			ev.preventDefault();
			depth = 0;
			e.drop.hidden = true;
			const file = ev.dataTransfer && ev.dataTransfer.files[ 0 ];
			if ( file ) this._open( file );

		} );
		// Stats start open on screens with room for them.
		e.stats.hidden = doc.defaultView.innerWidth < 700;
		e.statsButton.setAttribute( 'aria-expanded', String( ! e.stats.hidden ) );

	}

	/** Called with a File when the user picks or drops one. Chainable. */
	setOnOpen( fn ) { this._onOpen = fn; return this; }

	/** Shows the viewer's state. */
	update( s ) {

		const e = this.el;
		e.fileName.textContent = s.fileName || '';
		e.play.textContent = s.playing ? '❚❚' : '▶';
		e.play.setAttribute( 'aria-label', s.playing ? 'Pause' : 'Play' );
		const last = Math.max( 0, s.frames - 1 );
		e.timeline.max = String( last );
		// The timeline shows where playback is going (the frame on its way from the worker).
		if ( ! this._scrubbing && ! this._seeking && s.targetFrame >= 0 ) e.timeline.value = String( s.targetFrame );
		e.timeline.style.setProperty( '--buffered', s.frames ? ( 100 * s.framesReady / s.frames ).toFixed( 1 ) + '%' : '0%' );
		e.frameLabel.textContent = s.frames ? `${Math.max( 0, s.frame ) + 1} / ${s.frames}` : '0 / 0';
		e.frameLabel.dataset.frame = String( s.frame );
		if ( e.colorMode.value !== s.colorMode ) e.colorMode.value = s.colorMode;

		const loading = ! s.complete && s.error === null && s.frame < 0;
		e.progress.hidden = ! loading;
		if ( loading ) {

			const frac = s.bytesTotal ? s.bytesLoaded / s.bytesTotal : 0;
			e.progressBar.style.width = ( 100 * frac ).toFixed( 1 ) + '%';
			e.progressLabel.textContent = s.bytesTotal
				? `Loading ${fmtBytes( s.bytesLoaded )} of ${fmtBytes( s.bytesTotal )}`
				: `Loading ${fmtBytes( s.bytesLoaded )}`;

		}

		const h = s.header;
		const set = ( id, v ) => { this._doc.getElementById( id ).textContent = v; };
		set( 'stat-nodes', h ? h.nodes.toLocaleString( 'en' ) : '–' );
		set( 'stat-frames', h ? `${s.framesReady} / ${h.frames}` : '–' );
		set( 'stat-rbs', h ? h.rbCount.toLocaleString( 'en' ) : '–' );
		set( 'stat-crbs', h ? ( s.liveCrb === null ? `– (${h.crbCount} total)` : `${s.liveCrb} (${h.crbCount} total)` ) : '–' );
		set( 'stat-uns', h ? h.unCount.toLocaleString( 'en' ) : '–' );
		set( 'stat-size', s.fileBytes ? fmtBytes( s.fileBytes ) : '–' );
		set( 'stat-ratio', s.compression ? s.compression.toFixed( 1 ) + '×' : '–' );
		set( 'stat-eps', h ? `${Number( h.eps.toPrecision( 3 ) )} ${h.units}` : '–' );
		set( 'stat-decode', s.decodeMs === null ? '–' : s.decodeMs.toFixed( 2 ) + ' ms/frame' );
		set( 'stat-fps', s.fps ? s.fps.toFixed( 0 ) : '–' );
		set( 'stat-path', s.path ? ( s.path === 'gpu' ? 'GPU rigid' : 'CPU' + ( s.gpuReason ? ` (${s.gpuReason})` : '' ) ) : '–' );

	}

	/** Shows a failure in the page (not only in the console). */
	showError( error ) {

		const e = this.el;
		const detail = error instanceof Error ? error.message : String( error );
		const what = /truncated/.test( detail ) ? 'This file is incomplete (truncated).'
			: /bad signature|not a \.crb/.test( detail ) ? 'This is not a .crb file.'
				: /CRC|corrupt|malformed/i.test( detail ) ? 'This file is corrupt.'
					: 'Could not open this file.';
		const shown = this._viewer.framesReady > 0 ? ' The frames that arrived intact can still be played.' : '';
		e.message.replaceChildren();
		const strong = this._doc.createElement( 'strong' );
		strong.textContent = what + shown;
		const code = this._doc.createElement( 'code' );
		code.textContent = detail;
		e.message.append( strong, code );
		e.message.hidden = false;
		e.progress.hidden = true;

	}

	/** Hides the message. */
	clearError() {

		this.el.message.hidden = true;

	}

	dispose() {

		for ( const [ target, type, fn, opts ] of this._listeners ) target.removeEventListener( type, fn, opts );
		this._listeners = [];

	}

	_open( file ) {

		this.clearError();
		this._onOpen( file );

	}

	_on( target, type, fn, opts ) {

		target.addEventListener( type, fn, opts );
		this._listeners.push( [ target, type, fn, opts ] );

	}

}

export { CrbUi };
