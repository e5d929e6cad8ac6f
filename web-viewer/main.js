// The viewer page: init / onWindowResize / render, as three.js examples are laid out.
// URL parameters: ?file=<url of a .crb> (default data/demo.crb), &path=cpu (CPU fallback),
// &autoplay=0 (start paused), &dev (the unbundled modules, three.js through the import map,
// instead of src/viewer.bundle.js from build-js.mjs). window.__crbViewer exposes the viewer.
//
// The download starts first, from this small module, before three.js (the minified bundle)
// and the WebGL context exist: the worker fetches and decodes while they load.
import { CrbLoader } from './src/crb-loader.js';

performance.mark( 'crb-main-start' );
const params = new URLSearchParams( location.search );
const loader = new CrbLoader().load( params.get( 'file' ) || 'data/demo.crb' );
const { CrbViewer, CrbUi } = await import( params.has( 'dev' ) ? './src/viewer-entry.js' : './src/viewer.bundle.js' );
performance.mark( 'crb-modules-loaded' );

let viewer, ui;

init();

function init() {

	viewer = new CrbViewer( document.getElementById( 'view' ), { gpu: params.get( 'path' ) !== 'cpu', warmUp: params.get( 'warm' ) !== '0' } );
	performance.mark( 'crb-renderer-ready' );
	ui = new CrbUi( document, viewer ).setOnOpen( ( file ) => viewer.load( file ).setPlaying( true ) );
	viewer.setOnState( ( state ) => ui.update( state ) ).setOnError( ( error ) => ui.showError( error ) );
	if ( params.get( 'autoplay' ) === '0' ) viewer.setPlaying( false );
	viewer.load( loader );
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
