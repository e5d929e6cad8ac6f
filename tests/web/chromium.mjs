// Launch options for Debian's chromium (Playwright cannot download browsers here). Shared by
// the Playwright config, the benchmark and scripts.
export const CHROMIUM_PATH = process.env.CRB_CHROMIUM || '/usr/bin/chromium';
export const CHROMIUM_ARGS = [
	'--no-sandbox', // we run as root in CI containers
	'--disable-gpu', // WebGL2 then comes from SwiftShader (software), which is what CI has
	'--disable-background-networking', // the network is closed: no update/sync pings
	'--disable-component-update',
	'--disable-sync',
	'--no-first-run',
	'--disable-quic',
];
export const launchOptions = { executablePath: CHROMIUM_PATH, headless: true, args: CHROMIUM_ARGS };
