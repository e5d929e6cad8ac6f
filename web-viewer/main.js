// The viewer page: init / onWindowResize / render, as three.js examples are laid out.
// URL parameters: ?file=<url of a .crb> (default data/demo.crb), &path=cpu (CPU fallback),
// &autoplay=0 (start paused). window.__crbViewer exposes the viewer to tests.
import { CrbViewer } from './src/crb-viewer.js';
import { CrbUi } from './src/crb-ui.js';

let viewer, ui;

init();

function init() {

	const params = new URLSearchParams( location.search );
	viewer = new CrbViewer( document.getElementById( 'view' ), { gpu: params.get( 'path' ) !== 'cpu' } );
	ui = new CrbUi( document, viewer ).setOnOpen( ( file ) => viewer.load( file ).setPlaying( true ) );
	viewer.setOnState( ( state ) => ui.update( state ) ).setOnError( ( error ) => ui.showError( error ) );
	if ( params.get( 'autoplay' ) === '0' ) viewer.setPlaying( false );
	viewer.load( params.get( 'file' ) || 'data/demo.crb' );
	window.addEventListener( 'resize', onWindowResize );
	window.__crbViewer = viewer;
	requestAnimationFrame( render );

}

function onWindowResize() {

	viewer.resize();

}

function render( now ) {

	viewer.update( now );
	requestAnimationFrame( render );

}
