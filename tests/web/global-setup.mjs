// Before the web tests: build the WebAssembly decoder and the player package (idempotent, quick
// when up to date) and
// encode the test files with the workspace's crb CLI (always afresh, so the tests see the
// current encoder).
import { execFileSync } from 'node:child_process';
import path from 'node:path';
import { ROOT, ensureFixtures } from './fixtures.mjs';

export default async function globalSetup() {

	if ( ! process.env.CRB_WEB_SKIP_BUILD ) {

		execFileSync( 'bash', [ path.join( ROOT, 'web-viewer', 'build-wasm.sh' ) ], { cwd: ROOT, stdio: 'inherit' } );
		execFileSync( process.execPath, [ path.join( ROOT, 'web-viewer', 'build-js.mjs' ) ], { cwd: ROOT, stdio: 'inherit' } );

	}
	await ensureFixtures( { reuse: !! process.env.CRB_WEB_REUSE_FIXTURES } );

}
