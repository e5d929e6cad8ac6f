// The page `crb serve` hosts at /: upload a scene (.npy, .pc2, .glb or a .zip of .ply/.obj frames),
// watch its encode and play the result in a <crb-player>. Written against the service's HTTP
// API (docs: /v1/openapi.json):
//   POST /v1/jobs?format=F&eps=E|eps_rel=R&profile=P   the scene as the raw body (XMLHttpRequest,
//                                                      for the upload progress) → 202 + Job
//   GET  /v1/jobs/{id}/events                          Server-Sent Events, `job` = the Job JSON
//   GET  /v1/jobs/{id}                                 the Job (polled when a token is in use:
//                                                      EventSource cannot send headers)
//   GET  /v1/jobs/{id}/result                          the .crb
//   GET  /v1/jobs?limit=20                             recent jobs
// Errors are JSON `{"error": "…"}`; the page shows that message. A server started with --token
// answers 401: the page asks for the token, keeps it in sessionStorage and sends it as
// `Authorization: Bearer`; the result is then fetched with the header and given to the player as
// a blob: URL. ?job=ID opens a job (the shareable link).

// The player is loaded, not imported: a crb built without web-viewer/dist (no `npm run build`)
// has none, and the page must still upload, watch and download; it then says how to get playback.
const playerLoaded = import( '/player/crb-player.js' ).then( () => true, () => false );

const TOKEN_KEY = 'crb-token';
/** How often a job is polled when EventSource cannot be used (ms). */
const POLL_MS = 500;
/** Polling again after a network error (ms). */
const RETRY_MS = 2000;
const RECENT_LIMIT = 20;
const FORMATS = { npy: 'npy', pc2: 'pc2', zip: 'zip', glb: 'glb' };
/** ε field values each mode starts with (eps_rel: a fraction of the bounding-box diagonal). */
const EPS_DEFAULTS = { eps_rel: '0.001', eps: '0.01' };
/** The encoder's stages (Job.stage), as the page names them. */
const STAGES = {
	starting: 'Starting the encoder', // running, before the encoder's first report
	reading: 'Reading the scene',
	srb_construction: 'Finding rigid pieces (SRB construction)',
	srb_combination: 'Merging rigid pieces (SRB combination)',
	un_compression_1: 'Compressing free nodes (UN compression, pass 1)',
	crb_construction: 'Combining rigid bodies (CRB construction)',
	un_compression_2: 'Compressing free nodes (UN compression, pass 2)',
	entropy_coding: 'Entropy coding',
	verification: 'Verifying the error bound',
	writing: 'Writing the .crb',
};

const $ = ( id ) => document.getElementById( id );

/** An HTTP answer other than the one wanted; `message` is the server's `error`. */
class ApiError extends Error {

	constructor( status, message ) {

		super( message );
		this.status = status;

	}

}

let token = sessionStorage.getItem( TOKEN_KEY ) || null;
let scene = null; // the File picked or dropped
let watched = null; // the job on screen: { id, source (EventSource|null), timer, playing }
let resultUrl = null; // blob: URL of the result, when fetched with the token
let uploading = null; // the XMLHttpRequest of an upload under way
/** What to do again once the user gave a token, by name (each at most once). */
const afterToken = new Map();

init();

function init() {

	const form = $( 'upload-form' );
	const input = $( 'file-input' );
	input.addEventListener( 'change', () => {

		if ( input.files[ 0 ] ) selectScene( input.files[ 0 ] );
		input.value = ''; // picking the same file again fires `change` again

	} );
	form.addEventListener( 'submit', ( e ) => {

		e.preventDefault();
		upload();

	} );

	// ε: each mode keeps its own value.
	let mode = epsMode();
	const values = { ...EPS_DEFAULTS };
	for ( const radio of form.elements[ 'eps-mode' ] ) {

		radio.addEventListener( 'change', () => {

			values[ mode ] = $( 'eps-input' ).value;
			mode = epsMode();
			$( 'eps-input' ).value = values[ mode ];

		} );

	}

	$( 'token-form' ).addEventListener( 'submit', ( e ) => {

		e.preventDefault();
		const value = $( 'token-input' ).value.trim();
		if ( ! value ) return;
		token = value;
		sessionStorage.setItem( TOKEN_KEY, token );
		$( 'token-input' ).value = '';
		$( 'token-form' ).hidden = true;
		const again = [ ...afterToken.values() ];
		afterToken.clear();
		for ( const fn of again ) fn();

	} );

	$( 'copy-button' ).addEventListener( 'click', copyLink );
	$( 'refresh-button' ).addEventListener( 'click', refreshRecent );
	initDrop();

	const id = new URLSearchParams( location.search ).get( 'job' );
	if ( id ) openJob( id );
	refreshRecent();

}

// ---- picking a scene ----

function initDrop() {

	const overlay = $( 'drop-overlay' );
	const zone = $( 'drop-zone' );
	let depth = 0;
	const leave = () => {

		depth = 0;
		overlay.hidden = true;
		zone.classList.remove( 'dragging' );

	};

	document.addEventListener( 'dragenter', ( e ) => {

		e.preventDefault();
		depth ++;
		overlay.hidden = false;
		zone.classList.add( 'dragging' );

	} );
	document.addEventListener( 'dragover', ( e ) => e.preventDefault() );
	document.addEventListener( 'dragleave', () => { if ( -- depth <= 0 ) leave(); } );
	document.addEventListener( 'drop', ( e ) => {

		e.preventDefault();
		leave();
		const file = e.dataTransfer && e.dataTransfer.files[ 0 ];
		if ( file ) selectScene( file );

	} );

}

/** The upload format of a file name (its extension), or null. */
function formatOf( name ) {

	const ext = name.toLowerCase().split( '.' ).pop();
	return name.includes( '.' ) ? FORMATS[ ext ] ?? null : null;

}

function selectScene( file ) {

	scene = file;
	$( 'file-name' ).textContent = `${file.name} (${formatBytes( file.size )})`;
	const ok = formatOf( file.name ) !== null;
	showFormError( ok ? null : `${file.name}: pick a .npy, .pc2, .glb or .zip file` );
	$( 'encode-button' ).disabled = ! ok || uploading !== null;

}

function epsMode() {

	return $( 'upload-form' ).elements[ 'eps-mode' ].value;

}

function showFormError( message ) {

	$( 'form-error' ).textContent = message ?? '';
	$( 'form-error' ).hidden = ! message;

}

// ---- the API ----

/** Headers of an API call: the token, when there is one. */
function authHeaders() {

	return token ? { Authorization: 'Bearer ' + token } : {};

}

/** The ApiError for an HTTP answer: the JSON `error` when the body has one. */
function httpError( status, body ) {

	let message = `HTTP ${status}`;
	try {

		const json = JSON.parse( body );
		if ( json && typeof json.error === 'string' ) message = json.error;

	} catch {

		// Not JSON (a proxy's page): keep the status.

	}

	return new ApiError( status, message );

}

/** fetch() with the token; resolves with the Response when it is 2xx, else throws an ApiError. */
async function api( path, options = {} ) {

	let response;
	try {

		response = await fetch( path, { ...options, headers: { ...authHeaders(), ...options.headers } } );

	} catch ( e ) {

		throw new ApiError( 0, `the server could not be reached (${e.message})` );

	}

	if ( response.ok ) return response;
	throw httpError( response.status, await response.text() );

}

/**
 * A 401: shows the token form and remembers `retry` (under `name`) for when a token is given.
 * A token the server refused is forgotten.
 */
function needToken( name, retry ) {

	const form = $( 'token-form' );
	if ( token ) {

		token = null;
		sessionStorage.removeItem( TOKEN_KEY );
		$( 'token-hint' ).textContent = 'The server refused that token. Enter it again.';

	} else if ( form.hidden ) {

		$( 'token-hint' ).textContent = 'This server needs an access token.';

	}

	afterToken.set( name, retry );
	if ( form.hidden ) {

		form.hidden = false;
		$( 'token-input' ).focus();

	}

}

// ---- upload ----

function upload() {

	const file = scene;
	if ( ! file || uploading ) return;
	const format = formatOf( file.name );
	if ( ! format ) return showFormError( `${file.name}: pick a .npy, .pc2, .glb or .zip file` );
	const value = Number( $( 'eps-input' ).value );
	if ( ! ( value > 0 && Number.isFinite( value ) ) ) return showFormError( 'ε must be a number above 0' );
	showFormError( null );

	const query = new URLSearchParams( { format, [ epsMode() ]: String( value ), profile: $( 'profile-select' ).value } );
	stopWatching();
	resetJob();
	$( 'job' ).hidden = false;
	$( 'job-title' ).firstChild.textContent = 'Uploading ';
	$( 'job' ).scrollIntoView( { block: 'nearest' } );
	$( 'upload-status' ).hidden = false;
	$( 'encode-status' ).hidden = true;
	showUpload( 0, file.size );

	const xhr = new XMLHttpRequest();
	uploading = xhr;
	$( 'encode-button' ).disabled = true;
	xhr.open( 'POST', '/v1/jobs?' + query );
	for ( const [ k, v ] of Object.entries( authHeaders() ) ) xhr.setRequestHeader( k, v );
	xhr.setRequestHeader( 'Content-Type', 'application/octet-stream' );
	xhr.upload.addEventListener( 'progress', ( e ) => showUpload( e.loaded, e.lengthComputable ? e.total : file.size ) );
	xhr.addEventListener( 'loadend', () => {

		uploading = null;
		$( 'encode-button' ).disabled = scene === null || formatOf( scene.name ) === null;

	} );
	xhr.addEventListener( 'load', () => {

		if ( xhr.status === 202 ) {

			let job;
			try {

				job = JSON.parse( xhr.responseText );

			} catch {

				return uploadFailed( new ApiError( xhr.status, 'the server answered 202 without a job' ) );

			}

			showUpload( file.size, file.size );
			history.replaceState( null, '', '/?job=' + encodeURIComponent( job.id ) );
			watchJob( job.id, job );
			refreshRecent();
			return;

		}

		const error = httpError( xhr.status, xhr.responseText );
		if ( xhr.status === 401 ) {

			uploadFailed( null );
			needToken( 'upload', upload );
			return;

		}

		const retry = xhr.getResponseHeader( 'Retry-After' );
		if ( xhr.status === 503 && retry ) error.message += ` (try again in ${retry} s)`;
		uploadFailed( error );

	} );
	// The server may answer (413) and close before the whole body is sent: the browser then
	// reports a network error, not the answer.
	xhr.addEventListener( 'error', () => uploadFailed( new ApiError( 0, 'the upload failed: the connection closed (is the file over the server\'s upload limit?)' ) ) );
	xhr.addEventListener( 'abort', () => uploadFailed( new ApiError( 0, 'the upload was cancelled' ) ) );
	xhr.send( file );

}

function showUpload( loaded, total ) {

	const percent = total > 0 ? Math.min( 100, Math.round( 100 * loaded / total ) ) : 100;
	$( 'upload-progress' ).value = percent;
	$( 'upload-label' ).textContent = loaded >= total
		? `${formatBytes( total )} uploaded (100%)`
		: `${formatBytes( loaded )} of ${formatBytes( total )} (${percent}%)`;

}

function uploadFailed( error ) {

	$( 'job' ).hidden = true;
	if ( error ) showFormError( error.message );

}

// ---- a job ----

/** Shows job `id` (from ?job=ID): its state, live progress, and the result once done. */
function openJob( id ) {

	stopWatching();
	resetJob();
	$( 'job' ).hidden = false;
	$( 'job-id' ).textContent = id;
	showShare( id );
	watchJob( id, null );

}

function resetJob() {

	$( 'job-title' ).firstChild.textContent = 'Job ';
	$( 'job-id' ).textContent = '';
	$( 'upload-status' ).hidden = true;
	$( 'encode-status' ).hidden = false;
	$( 'job-state' ).textContent = '–';
	$( 'job-state' ).dataset.state = '';
	$( 'job-feed' ).textContent = '';
	$( 'encode-progress' ).removeAttribute( 'value' );
	$( 'job-stage' ).textContent = '';
	$( 'job-stage' ).dataset.stage = '';
	$( 'job-error' ).hidden = true;
	$( 'report' ).hidden = true;
	$( 'share' ).hidden = true;
	$( 'player-slot' ).replaceChildren(); // the player frees its worker and context
	if ( resultUrl ) URL.revokeObjectURL( resultUrl );
	resultUrl = null;

}

/**
 * Follows job `id` (`job`: what is known already, or null): Server-Sent Events without a token,
 * polling with one (EventSource sends no headers).
 */
function watchJob( id, job ) {

	stopWatching();
	const w = { id, source: null, timer: 0, playing: false };
	watched = w;
	showShare( id );
	if ( job ) showJob( w, job, 'upload' );
	if ( job && isFinal( job ) ) return;
	if ( token ) poll( w );
	else listen( w );

}

function stopWatching() {

	if ( ! watched ) return;
	watched.source?.close();
	clearTimeout( watched.timer );
	watched = null;

}

const isFinal = ( job ) => job.state === 'done' || job.state === 'failed';

function listen( w ) {

	const source = new EventSource( `/v1/jobs/${encodeURIComponent( w.id )}/events` );
	w.source = source;
	let heard = false;
	source.addEventListener( 'job', ( e ) => {

		if ( watched !== w ) return;
		heard = true;
		const job = JSON.parse( e.data );
		showJob( w, job, 'events' );
		if ( isFinal( job ) ) source.close(); // the server ends the stream; do not reconnect

	} );
	source.addEventListener( 'deleted', () => {

		if ( watched !== w ) return;
		source.close();
		showDeleted();

	} );
	source.addEventListener( 'error', () => {

		if ( watched !== w ) return;
		// Refused (404, 401: EventSource does not say which) or never opened: a plain GET says
		// why, and polling goes on from there. A stream that dropped after events reconnects on
		// its own (the server sends the current state first).
		if ( source.readyState === EventSource.CLOSED || ! heard ) {

			source.close();
			w.source = null;
			poll( w );

		} else {

			$( 'job-feed' ).textContent = '(reconnecting…)';

		}

	} );

}

async function poll( w ) {

	if ( watched !== w ) return;
	let job;
	try {

		job = await ( await api( `/v1/jobs/${encodeURIComponent( w.id )}` ) ).json();

	} catch ( e ) {

		if ( watched !== w ) return;
		if ( e.status === 401 ) {

			needToken( 'job', () => { if ( watched === w ) poll( w ); } );
			$( 'job-feed' ).textContent = '(waiting for the access token)';

		} else if ( e.status === 0 ) {

			$( 'job-feed' ).textContent = `(${e.message}; trying again)`;
			w.timer = setTimeout( () => poll( w ), RETRY_MS );

		} else {

			showJobError( e.status === 404 ? `job ${w.id}: ${e.message} (it may have been deleted)` : e.message );

		}

		return;

	}

	if ( watched !== w ) return;
	showJob( w, job, 'poll' );
	if ( ! isFinal( job ) ) w.timer = setTimeout( () => poll( w ), POLL_MS );

}

/** Shows a Job JSON; `source`: where it came from ('upload', 'events' or 'poll'). */
function showJob( w, job, source ) {

	$( 'job-title' ).firstChild.textContent = 'Job ';
	$( 'job-id' ).textContent = job.id;
	$( 'encode-status' ).hidden = false;
	const state = $( 'job-state' );
	state.textContent = job.state;
	state.dataset.state = job.state;
	$( 'job-feed' ).textContent = isFinal( job ) ? '' : source === 'events' ? '(live)' : source === 'poll' ? `(checked every ${POLL_MS / 1000} s)` : '';
	document.title = `crb job ${job.id.slice( 0, 8 )}: ${job.state}`;

	const bar = $( 'encode-progress' );
	const stage = $( 'job-stage' );
	stage.dataset.stage = job.stage ?? '';
	stage.dataset.source = source;
	const attempt = job.attempts > 1 ? ` (attempt ${job.attempts} of ${job.max_attempts})` : '';
	switch ( job.state ) {

		case 'queued':
			bar.removeAttribute( 'value' );
			stage.textContent = 'Waiting in the queue' + attempt;
			break;
		case 'running':
			if ( job.percent === null || job.percent === undefined ) bar.removeAttribute( 'value' );
			else bar.value = job.percent;
			stage.textContent = ( job.stage ? STAGES[ job.stage ] ?? job.stage : 'Starting' )
				+ ( job.percent === null || job.percent === undefined ? '' : ` (${Math.round( job.percent )}%)` ) + attempt;
			break;
		case 'done':
			bar.value = 100;
			stage.textContent = 'Done' + ( job.report ? ` in ${formatSeconds( job.report.seconds )}` : '' );
			break;
		default:
			bar.value = 0;
			stage.textContent = 'Failed' + ( job.attempts > 1 ? ` after ${job.attempts} attempts` : '' );

	}

	if ( job.state === 'failed' ) showJobError( job.error || 'the encode failed (no reason given)' );
	else $( 'job-error' ).hidden = true;

	if ( job.state === 'done' && ! w.playing ) {

		w.playing = true;
		showReport( job.report );
		play( w, job );
		refreshRecent();

	} else if ( job.state === 'failed' && source !== 'upload' ) {

		refreshRecent();

	}

}

function showJobError( message ) {

	$( 'job-error' ).textContent = message;
	$( 'job-error' ).hidden = false;

}

function showDeleted() {

	$( 'job-state' ).textContent = 'deleted';
	$( 'job-state' ).dataset.state = 'deleted';
	$( 'job-feed' ).textContent = '';
	$( 'encode-progress' ).value = 0;
	$( 'job-stage' ).textContent = 'The job was deleted';
	refreshRecent();

}

function showReport( report ) {

	if ( ! report ) return;
	const count = ( n ) => Number( n ).toLocaleString( 'en' );
	$( 'report-nodes' ).textContent = count( report.nodes );
	$( 'report-frames' ).textContent = count( report.frames );
	$( 'report-rbs' ).textContent = count( report.rbs );
	$( 'report-crbs' ).textContent = count( report.crbs );
	$( 'report-uns' ).textContent = count( report.uns );
	$( 'report-bytes' ).textContent = `${formatBytes( report.bytes )} (${count( report.bytes )} bytes)`;
	$( 'report-factor' ).textContent = `${Number( report.compression_factor ).toFixed( 1 )}×`;
	$( 'report-error' ).textContent = Number( report.max_error ).toPrecision( 3 );
	$( 'report-seconds' ).textContent = formatSeconds( report.seconds );
	$( 'report' ).hidden = false;

}

/** Plays the result: its URL, or with a token a blob: URL of it (the player sends no headers). */
async function play( w, job ) {

	const url = job.result_url || `/v1/jobs/${encodeURIComponent( job.id )}/result`;
	let src = url;
	if ( token ) {

		let blob;
		try {

			blob = await ( await api( url ) ).blob();

		} catch ( e ) {

			if ( watched !== w ) return;
			if ( e.status === 401 ) needToken( 'result', () => { if ( watched === w ) play( w, job ); } );
			else showJobError( `the result could not be fetched: ${e.message}` );
			return;

		}

		if ( watched !== w ) return;
		if ( resultUrl ) URL.revokeObjectURL( resultUrl );
		resultUrl = src = URL.createObjectURL( blob );

	}

	const download = $( 'download-link' );
	download.hidden = false;
	download.href = src;
	download.download = `${job.id}.crb`;
	if ( ! await playerLoaded ) {

		if ( watched !== w ) return;
		const note = document.createElement( 'p' );
		note.textContent = 'This server was built without the player, so the result cannot play here: download it. '
			+ 'For playback, run `npm ci && npm run build` in the crb repository and rebuild crb, '
			+ 'or start `crb serve --viewer-dir web-viewer` from a built checkout.';
		$( 'player-slot' ).replaceChildren( note );
		return;

	}

	const player = document.createElement( 'crb-player' );
	player.setAttribute( 'aria-label', `The encoded scene of job ${job.id}` );
	player.autoplay = true;
	player.loop = true;
	player.controls = true;
	player.src = src;
	$( 'player-slot' ).replaceChildren( player );

}

// ---- the shareable link ----

function showShare( id ) {

	$( 'share-link' ).value = new URL( '/?job=' + encodeURIComponent( id ), location.href ).href;
	$( 'copy-status' ).textContent = '';
	$( 'download-link' ).hidden = true;
	$( 'share' ).hidden = false;

}

async function copyLink() {

	const input = $( 'share-link' );
	let copied = false;
	try {

		await navigator.clipboard.writeText( input.value );
		copied = true;

	} catch {

		// No clipboard API (plain http on another host): the old way.
		input.select();
		copied = document.execCommand( 'copy' );

	}

	$( 'copy-status' ).textContent = copied ? 'Copied.' : 'Select the link and copy it.';

}

// ---- recent jobs ----

async function refreshRecent() {

	let list;
	try {

		list = await ( await api( `/v1/jobs?limit=${RECENT_LIMIT}` ) ).json();

	} catch ( e ) {

		if ( e.status === 401 ) {

			needToken( 'recent', refreshRecent );
			showRecentError( 'Enter the access token to see the jobs.' );

		} else {

			showRecentError( `The jobs could not be listed: ${e.message}` );

		}

		return;

	}

	showRecentError( null );
	const items = list.jobs.map( ( job ) => {

		const a = document.createElement( 'a' );
		a.href = '/?job=' + encodeURIComponent( job.id );
		const badge = document.createElement( 'span' );
		badge.className = 'badge';
		badge.dataset.state = job.state;
		badge.textContent = job.state;
		const id = document.createElement( 'code' );
		id.textContent = job.id.slice( 0, 8 );
		const details = document.createElement( 'span' );
		details.className = 'note';
		const when = job.created_at ? new Date( job.created_at ).toLocaleString() : '';
		const size = job.report ? ` → ${formatBytes( job.report.bytes )}` : '';
		details.textContent = `${job.format}, ${formatBytes( job.upload_bytes )}${size} · ${when}`;
		a.append( badge, id, details );
		const li = document.createElement( 'li' );
		li.append( a );
		return li;

	} );
	$( 'recent-list' ).replaceChildren( ...items );
	$( 'recent-empty' ).hidden = items.length > 0;

}

function showRecentError( message ) {

	$( 'recent-error' ).textContent = message ?? '';
	$( 'recent-error' ).hidden = ! message;

}

// ---- formatting ----

function formatBytes( n ) {

	n = Number( n ) || 0;
	if ( n < 1000 ) return `${n} B`;
	const units = [ 'kB', 'MB', 'GB', 'TB' ];
	let i = - 1;
	do {

		n /= 1000;
		i ++;

	} while ( n >= 1000 && i < units.length - 1 );
	return `${n.toFixed( n < 10 ? 2 : 1 )} ${units[ i ]}`;

}

function formatSeconds( s ) {

	return `${Number( s ).toFixed( s < 10 ? 2 : 1 )} s`;

}
