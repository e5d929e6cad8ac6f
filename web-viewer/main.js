// The viewer page: one full-window <crb-player>, plus the page's ways to open a file: the URL,
// a file picker and drag and drop. URL parameters: ?file=<url of a .crb> (default
// data/demo.crb), &path=cpu (CPU fallback), &autoplay=0 (start paused), &frameMemory=MiB (the
// player's frame-memory), &dev (the unbundled modules, three.js through the import map, instead
// of the package in dist/).
// window.__crbViewer is the player's CrbViewer (for tests and the console).
const params = new URLSearchParams( location.search );
await import( params.has( 'dev' ) ? './src/crb-player.js' : './dist/crb-player.js' );

const player = document.getElementById( 'player' );
const fileName = document.getElementById( 'file-name' );

init();

function init() {

	if ( params.get( 'path' ) === 'cpu' ) player.setAttribute( 'path', 'cpu' );
	player.autoplay = params.get( 'autoplay' ) !== '0';
	if ( params.has( 'frameMemory' ) ) player.setAttribute( 'frame-memory', params.get( 'frameMemory' ) );
	player.toggleAttribute( 'show-stats', innerWidth >= 700 ); // on screens with room for them
	player.src = params.get( 'file' ) || 'data/demo.crb';
	player.addEventListener( 'load', () => { fileName.textContent = player.stats.fileName; } );
	player.focus();
	Object.defineProperty( window, '__crbViewer', { get: () => player.viewer ?? undefined } );

	const input = document.getElementById( 'file-input' );
	document.getElementById( 'open-button' ).addEventListener( 'click', () => input.click() );
	input.addEventListener( 'change', () => {

		if ( input.files[ 0 ] ) open( input.files[ 0 ] );
		input.value = '';

	} );

	// Drag and drop anywhere on the page.
	const overlay = document.getElementById( 'drop-overlay' );
	let depth = 0;
	document.addEventListener( 'dragenter', ( e ) => { e.preventDefault(); depth ++; overlay.hidden = false; } );
	document.addEventListener( 'dragover', ( e ) => e.preventDefault() );
	document.addEventListener( 'dragleave', () => { if ( -- depth <= 0 ) { depth = 0; overlay.hidden = true; } } );
	document.addEventListener( 'drop', ( e ) => {

		e.preventDefault();
		depth = 0;
		overlay.hidden = true;
		const file = e.dataTransfer && e.dataTransfer.files[ 0 ];
		if ( file ) open( file );

	} );

}

function open( file ) {

	player.autoplay = true;
	player.load( file );
	player.focus();

}
