/**
 * crb-ui.js: the controls of a `<crb-player>` (its shadow DOM, crb-player-template.js), bound to
 * the element's API, and the display of its state: frame counter, timeline (with the
 * streamed-in part shaded), progress, stats, messages. Also the keyboard (on the element:
 * space plays/pauses, arrows step a frame, Home/End go to the first/last frame) and the
 * double-click / double-tap that frames the content.
 *
 *     const ui = new CrbUi( shadowRoot, player );
 *     ui.update( state );        // a CrbViewer.state()-shaped snapshot
 *     ui.showError( error );
 *     ui.dispose();
 */
import { CrbLoader } from './crb-loader.js';

/** 12,345 (no Intl: its first use costs more than the rest of the page's start-up). */
const fmtCount = ( n ) => String( n ).replace( /\B(?=(\d{3})+(?!\d))/g, ',' );
const fmtBytes = ( n ) => ( n >= 1 << 20 ? ( n / ( 1 << 20 ) ).toFixed( 2 ) + ' MiB' : n >= 1024 ? ( n / 1024 ).toFixed( 1 ) + ' KiB' : n + ' B' );

/** Two taps this close in time (ms) and space (px) are a double tap. */
const DOUBLE_TAP_MS = 300;
const DOUBLE_TAP_PX = 30;
/** A touch that moves further than this (px) is a drag, not a tap. */
const TAP_SLOP_PX = 10;

const ERROR_TEXT = {
	truncated: 'This file is incomplete (truncated).',
	format: 'This is not a .crb file.',
	version: 'This .crb file is of a format version this player does not read.',
	corrupt: 'This file is corrupt.',
	'too-large': 'This file needs more memory than the player may use.',
	network: 'Could not open this file.',
	decoder: 'Could not open this file.',
	unsupported: 'This browser cannot play .crb files.',
	record: 'Could not record a video.',
};

class CrbUi {

	/**
	 * @param {ShadowRoot} root the player's shadow root (crb-player-template.js markup)
	 * @param {HTMLElement} player the `<crb-player>`: play(), pause(), seek(), fit(), record(), attributes
	 */
	constructor( root, player ) {

		this._root = root;
		this._player = player;
		this._scrubbing = false;
		this._seeking = false;
		this._listeners = [];
		this._lastTap = null;
		this._framesReady = 0;
		this._stats = {};
		this._next = undefined;
		const $ = ( id ) => root.getElementById( id );
		this.el = {
			play: $( 'play-button' ), timeline: $( 'timeline' ), frameLabel: $( 'frame-label' ),
			speed: $( 'speed' ), loop: $( 'loop' ), colorMode: $( 'color-mode' ),
			fit: $( 'fit-button' ), record: $( 'record-button' ), framing: $( 'framing' ), flat: $( 'flat' ),
			optionsButton: $( 'options-button' ), options: $( 'options' ),
			statsButton: $( 'stats-button' ), stats: $( 'stats' ), view: $( 'view' ),
			progress: $( 'progress' ), progressBar: $( 'progress-bar' ), progressLabel: $( 'progress-label' ),
			message: $( 'message' ),
		};
		const e = this.el;
		this._on( e.play, 'click', () => ( player.playing ? player.pause() : player.play() ) );
		this._on( e.timeline, 'pointerdown', () => { this._scrubbing = true; } );
		this._on( e.timeline, 'touchstart', () => { this._scrubbing = true; }, { passive: true } );
		this._on( e.timeline, 'pointerup', () => { this._scrubbing = false; } );
		this._on( e.timeline, 'touchend', () => { this._scrubbing = false; } );
		this._on( e.timeline, 'change', () => { this._scrubbing = false; } );
		this._on( e.timeline, 'input', () => {

			// Read first: pause() re-renders the controls, timeline included.
			const f = Number( e.timeline.value );
			this._seeking = true;
			player.pause();
			player.seek( f );
			this._seeking = false;

		} );
		this._on( e.speed, 'change', () => { player.speed = Number( e.speed.value ); } );
		this._on( e.loop, 'change', () => { player.loop = e.loop.checked; } );
		this._on( e.colorMode, 'change', () => { player.color = e.colorMode.value; } );
		this._on( e.framing, 'change', () => { player.framing = e.framing.value; } );
		this._on( e.flat, 'change', () => { player.shading = e.flat.checked ? 'flat' : 'smooth'; } );
		this._on( e.optionsButton, 'click', () => this._showOptions( e.options.hidden ) );
		this._on( e.fit, 'click', () => player.fit() );
		this._on( e.record, 'click', () => this._record() );
		this._on( e.statsButton, 'click', () => this.showStats( e.stats.hidden ) );
		this._on( player, 'keydown', ( ev ) => this._onKey( ev ) );
		this._on( e.view, 'dblclick', () => player.fit() );
		this._on( e.view, 'pointerdown', ( ev ) => { this._down = { x: ev.clientX, y: ev.clientY, id: ev.pointerId }; } );
		this._on( e.view, 'pointerup', ( ev ) => this._onTap( ev ) );
		this.showStats( player.hasAttribute( 'show-stats' ) );

	}

	/**
	 * Shows a state snapshot (CrbViewer.state() or the player's own before its view exists), at
	 * the next animation frame: a stream sends many in a row, and only the last is drawn.
	 */
	update( s ) {

		if ( this._next === undefined ) requestAnimationFrame( () => this._draw() );
		this._next = s;

	}

	_draw() {

		const s = this._next;
		this._next = undefined;
		if ( this._listeners.length === 0 ) return; // disposed meanwhile
		const e = this.el;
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
		if ( e.loop.checked !== s.loop ) e.loop.checked = s.loop;
		if ( e.framing.value !== s.framing ) e.framing.value = s.framing;
		if ( e.flat.checked !== ( s.shading === 'flat' ) ) e.flat.checked = s.shading === 'flat';
		this._showSpeed( s.speed );
		this._framesReady = s.framesReady;
		e.record.disabled = ! s.complete || s.error !== null;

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
		const set = ( id, v ) => {

			const el = this._stats[ id ] ??= this._root.getElementById( id );
			if ( el.textContent !== v ) el.textContent = v;

		};
		set( 'stat-nodes', h ? fmtCount( h.nodes ) : '–' );
		set( 'stat-frames', h ? `${s.framesReady} / ${h.frames}` : '–' );
		set( 'stat-rbs', h ? fmtCount( h.rbCount ) : '–' );
		set( 'stat-crbs', h ? ( s.liveCrb === null ? `– (${h.crbCount} total)` : `${s.liveCrb} (${h.crbCount} total)` ) : '–' );
		set( 'stat-uns', h ? fmtCount( h.unCount ) : '–' );
		set( 'stat-size', s.fileBytes ? fmtBytes( s.fileBytes ) : '–' );
		set( 'stat-ratio', s.compression ? s.compression.toFixed( 1 ) + '×' : '–' );
		set( 'stat-eps', h ? `${Number( h.eps.toPrecision( 3 ) )} ${h.units}` : '–' );
		set( 'stat-decode', s.decodeMs === null ? '–' : s.decodeMs.toFixed( 2 ) + ' ms/frame' );
		set( 'stat-fps', s.fps ? s.fps.toFixed( 0 ) : '–' );
		set( 'stat-path', s.path ? ( s.path === 'gpu' ? 'GPU rigid' : 'CPU' + ( s.gpuReason ? ` (${s.gpuReason})` : '' ) ) : '–' );

	}

	/** Shows a failure in the player (not only in the console). */
	showError( error, type = CrbLoader.errorType( error ) ) {

		const e = this.el;
		const detail = error instanceof Error ? error.message : String( error );
		const shown = this._framesReady > 0 ? ' The frames that arrived intact can still be played.' : '';
		const strong = document.createElement( 'strong' );
		strong.textContent = ERROR_TEXT[ type ] + shown;
		const code = document.createElement( 'code' );
		code.textContent = detail;
		e.message.replaceChildren( strong, code );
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

	/** Opens or closes the stats panel (the button, or the player's `show-stats` attribute). */
	showStats( open ) {

		this.el.stats.hidden = ! open;
		this.el.statsButton.setAttribute( 'aria-expanded', String( open ) );

	}

	_showOptions( open ) {

		this.el.options.hidden = ! open;
		this.el.optionsButton.setAttribute( 'aria-expanded', String( open ) );

	}

	_showSpeed( speed ) {

		const select = this.el.speed;
		const value = String( speed );
		if ( ! [ ...select.options ].some( ( o ) => o.value === value ) ) select.add( new Option( `${value}×`, value ) );
		if ( select.value !== value ) select.value = value;

	}

	_onKey( ev ) {

		// The focused control keeps its own keys (the timeline its arrows, a button its space).
		const target = ev.composedPath()[ 0 ];
		const tag = target && target.tagName;
		if ( tag === 'INPUT' || tag === 'SELECT' || tag === 'BUTTON' && ( ev.key === ' ' || ev.key === 'Enter' ) ) return;
		const player = this._player;
		const step = { ArrowRight: 1, ArrowLeft: - 1 }[ ev.key ];
		if ( ev.key === ' ' ) {

			player.playing ? player.pause() : player.play();

		} else if ( step !== undefined ) {

			player.pause();
			player.seek( Math.max( 0, player.targetFrame ) + step );

		} else if ( ev.key === 'Home' || ev.key === 'End' ) {

			player.pause();
			player.seek( ev.key === 'Home' ? 0 : player.frames - 1 );

		} else if ( ev.key === 'Escape' && ! this.el.options.hidden ) {

			this._showOptions( false );

		} else {

			return;

		}

		ev.preventDefault();

	}

	/** A second tap of a finger on the view, soon after and near the first, frames the content. */
	_onTap( ev ) {

		const down = this._down;
		this._down = null;
		if ( ev.pointerType !== 'touch' || ! down || down.id !== ev.pointerId ) return;
		if ( Math.hypot( ev.clientX - down.x, ev.clientY - down.y ) > TAP_SLOP_PX ) return;
		const last = this._lastTap;
		if ( last && ev.timeStamp - last.t < DOUBLE_TAP_MS && Math.hypot( ev.clientX - last.x, ev.clientY - last.y ) < DOUBLE_TAP_PX ) {

			this._lastTap = null;
			this._player.fit();

		} else {

			this._lastTap = { t: ev.timeStamp, x: ev.clientX, y: ev.clientY };

		}

	}

	async _record() {

		const button = this.el.record;
		if ( button.getAttribute( 'aria-pressed' ) === 'true' ) return;
		button.setAttribute( 'aria-pressed', 'true' );
		button.textContent = '■';
		try {

			const blob = await this._player.record();
			const a = document.createElement( 'a' );
			a.href = URL.createObjectURL( blob );
			a.download = ( this._player.stats.fileName || 'scene' ).replace( /\.crb$/i, '' ) + '.webm';
			a.click();
			setTimeout( () => URL.revokeObjectURL( a.href ), 10_000 );

		} catch ( error ) {

			this.showError( error, 'record' );

		} finally {

			button.setAttribute( 'aria-pressed', 'false' );
			button.textContent = 'Rec';

		}

	}

	_on( target, type, fn, opts ) {

		target.addEventListener( type, fn, opts );
		this._listeners.push( [ target, type, fn, opts ] );

	}

}

export { CrbUi };
