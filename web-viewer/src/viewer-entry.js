// The viewer's main-thread modules, as one entry: bundled (with three.js) and minified into
// viewer.bundle.js by web-viewer/build-js.mjs; main.js loads the bundle (or, with ?dev, this).
export { CrbViewer } from './crb-viewer.js';
export { CrbUi } from './crb-ui.js';
