/**
 * crb-assets.js: where the decoder worker and the .wasm are, relative to the module that loads
 * them. In the source tree they are `decoder-worker.js` beside this file and `../pkg/`; the
 * package build (build-js.mjs) swaps this module for one that points next to `crb-player.js`.
 */
const CrbAssets = {
	workerUrl: new URL( './decoder-worker.js', import.meta.url ),
	wasmUrl: new URL( '../pkg/crb_decoder_bg.wasm', import.meta.url ),
};

export { CrbAssets };
