// What <crb-player> loads once it is in view: the renderer side, with three.js. A chunk of its
// own in the package (build-js.mjs), so the download starts before it has arrived.
export { CrbViewer } from './crb-viewer.js';
