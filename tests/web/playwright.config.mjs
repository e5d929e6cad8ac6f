// Playwright configuration for the web viewer tests: Debian's chromium (Playwright cannot
// download its own browsers here), headless, WebGL2 through SwiftShader. One worker: the
// machine has 2 cores and software WebGL is CPU-heavy.
import { defineConfig } from '@playwright/test';
import { launchOptions } from './chromium.mjs';

const PORT = Number( process.env.CRB_WEB_PORT || 8765 );

export default defineConfig( {
	testDir: '.',
	testMatch: /.*\.spec\.mjs$/,
	outputDir: '../../target/playwright-results',
	timeout: 90_000,
	expect: { timeout: 20_000 },
	workers: 1,
	retries: 0,
	reporter: [ [ 'list' ] ],
	globalSetup: './global-setup.mjs',
	use: {
		browserName: 'chromium',
		launchOptions,
		baseURL: `http://127.0.0.1:${PORT}/`,
		viewport: { width: 1000, height: 700 },
	},
	webServer: {
		command: `node web-viewer/server.mjs --port ${PORT} --data target/web-fixtures`,
		cwd: '../..',
		url: `http://127.0.0.1:${PORT}/`,
		reuseExistingServer: false,
		timeout: 30_000,
	},
} );
