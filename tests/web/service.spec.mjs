// The page `crb serve` hosts at /, end to end against the real server binary (CRB_BIN, default
// target/release/crb) on a free port with a data directory of its own: upload a scene through
// the page, watch the upload and the encode's progress, play the result, open the shareable
// link in a fresh browser context; a failed job shows the server's error; a bad upload shows
// the server's 422 message, one over
// --max-upload its 413; a server with --token asks for the token and then works (polling
// instead of Server-Sent Events).
// CRB_VIEWER_DIR (the web-viewer/ folder) makes the server serve the page and the player from a
// working copy (--viewer-dir) instead of the copy built into the binary.
import { test, expect } from '@playwright/test';
import { spawn } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { ROOT, pointScene, writeNpy } from './fixtures.mjs';
import { watchErrors } from './helpers.mjs';

const CRB = process.env.CRB_BIN || path.join( ROOT, 'target', 'release', 'crb' );
const STAGES = [ 'reading', 'srb_construction', 'srb_combination', 'un_compression_1', 'crb_construction', 'un_compression_2', 'entropy_coding', 'verification', 'writing' ];
/** Enough frames that playback shows motion, enough free particles that the encode takes a moment. */
const SCENE = { clusters: 20, perEdge: 8, frames: 150, particles: 8000, seed: 5 };

/**
 * Starts `crb serve` on a free port in a fresh data directory; resolves with
 * { url, stop(), log() } once it printed its listening line.
 */
async function startServer( extra = [] ) {

	const dataDir = fs.mkdtempSync( path.join( os.tmpdir(), 'crb-serve-test-' ) );
	const args = [ 'serve', '--addr', '127.0.0.1:0', '--data-dir', dataDir, ...extra ];
	if ( process.env.CRB_VIEWER_DIR ) args.push( '--viewer-dir', process.env.CRB_VIEWER_DIR );
	const child = spawn( CRB, args, { stdio: [ 'ignore', 'pipe', 'pipe' ] } );
	let stderr = '';
	const log = () => stderr;
	const url = await new Promise( ( resolve, reject ) => {

		const timer = setTimeout( () => reject( new Error( `crb serve did not start in 20 s:\n${stderr}` ) ), 20_000 );
		child.stderr.on( 'data', ( chunk ) => {

			stderr += chunk;
			const m = stderr.match( /^crb serve: listening on (http:\/\/127\.0\.0\.1:(\d+))$/m );
			if ( m ) {

				clearTimeout( timer );
				resolve( m[ 1 ] );

			}

		} );
		child.stdout.on( 'data', () => {} ); // drained, so a chatty server never blocks
		child.on( 'error', ( e ) => {

			clearTimeout( timer );
			reject( e );

		} );
		child.on( 'exit', ( code, signal ) => {

			clearTimeout( timer );
			reject( new Error( `crb serve exited (${code ?? signal}) before listening:\n${stderr}` ) );

		} );

	} );
	const stop = async () => {

		if ( child.exitCode === null && child.signalCode === null ) {

			const exited = new Promise( ( resolve ) => child.once( 'exit', resolve ) );
			child.kill( 'SIGTERM' );
			const slow = setTimeout( () => child.kill( 'SIGKILL' ), 10_000 );
			await exited;
			clearTimeout( slow );

		}

		fs.rmSync( dataDir, { recursive: true, force: true } );

	};

	return { url, stop, log };

}

/** Records, in the page, every frame a player shows and every text the job panel showed. */
async function recordPage( page ) {

	await page.addInitScript( () => {

		window.__frames = new Set();
		window.__seen = [];
		document.addEventListener( 'frame', ( e ) => window.__frames.add( e.detail.frame ) );
		addEventListener( 'DOMContentLoaded', () => {

			for ( const id of [ 'upload-label', 'job-stage', 'job-state' ] ) {

				const el = document.getElementById( id );
				// With the job's state at that moment (the stage is only meaningful while running).
				const note = () => window.__seen.push( { id, text: el.textContent, stage: el.dataset.stage ?? null, source: el.dataset.source ?? null, state: document.getElementById( 'job-state' ).dataset.state } );
				new MutationObserver( note ).observe( el, { subtree: true, childList: true, characterData: true, attributes: true } );

			}

		} );

	} );

}

/** Waits until the page's player has shown `n` different frames; returns them. */
async function waitFrames( page, n, timeout = 60_000 ) {

	await page.waitForFunction( ( k ) => window.__frames.size >= k && document.querySelector( 'crb-player' )?.currentFrame >= 0, n, { timeout } );
	return page.evaluate( () => [ ...window.__frames ] );

}

/** Waits for the job on the page to end; it must be done (else: the error the page shows). */
async function expectDone( page ) {

	await expect( page.locator( '#job-state' ) ).toHaveAttribute( 'data-state', /^(done|failed)$/, { timeout: 120_000 } );
	const error = await page.locator( '#job-error' ).evaluate( ( el ) => el.hidden ? '' : el.textContent );
	expect( await page.locator( '#job-state' ).textContent(), error ).toBe( 'done' );

}

let tmp = null;
let sceneFile = null;
let server = null;

test.beforeAll( async () => {

	tmp = fs.mkdtempSync( path.join( os.tmpdir(), 'crb-service-spec-' ) );
	sceneFile = path.join( tmp, 'scene.npy' );
	const { data, shape } = pointScene( SCENE );
	writeNpy( sceneFile, data, shape );
	server = await startServer();

} );

test.afterAll( async () => {

	await server?.stop();
	if ( tmp ) fs.rmSync( tmp, { recursive: true, force: true } );

} );

test.afterEach( async ( {}, testInfo ) => { // eslint-disable-line no-empty-pattern

	if ( testInfo.status !== testInfo.expectedStatus && server ) await testInfo.attach( 'crb serve stderr', { body: server.log(), contentType: 'text/plain' } );

} );

test( 'upload a scene: upload progress, encode stages from the event stream, report, playback; the shareable link plays in a fresh context', async ( { page, browser } ) => {

	test.setTimeout( 180_000 );
	const errors = watchErrors( page );
	await recordPage( page );
	const requests = [];
	page.on( 'request', ( r ) => requests.push( `${r.method()} ${new URL( r.url() ).pathname}` ) );
	await page.goto( server.url + '/' );
	await expect( page.getByRole( 'button', { name: 'Encode' } ) ).toBeDisabled();
	await page.setInputFiles( '#file-input', sceneFile );
	await expect( page.locator( '#file-name' ) ).toContainText( 'scene.npy' );
	// The default ε: relative, 0.001 of the bounding-box diagonal.
	await expect( page.getByLabel( 'Relative to the bounding box diagonal' ) ).toBeChecked();
	await expect( page.locator( '#eps-input' ) ).toHaveValue( '0.001' );
	await page.getByRole( 'button', { name: 'Encode' } ).click();

	// The upload's progress bar, then the job.
	await expect( page.locator( '#upload-status' ) ).toBeVisible();
	await expect( page.locator( '#upload-label' ) ).toHaveText( /uploaded \(100%\)/ );
	expect( await page.locator( '#upload-progress' ).evaluate( ( el ) => el.value ) ).toBe( 100 );
	await expectDone( page );
	const post = requests.find( ( r ) => r.startsWith( 'POST /v1/jobs' ) );
	expect( post, requests.join( '\n' ) ).toBeTruthy();
	expect( requests.some( ( r ) => /^GET \/v1\/jobs\/[0-9a-f]{32}\/events$/.test( r ) ), requests.join( '\n' ) ).toBe( true );

	const seen = await page.evaluate( () => window.__seen );
	const uploads = seen.filter( ( s ) => s.id === 'upload-label' ).map( ( s ) => s.text );
	expect( uploads.some( ( t ) => /\(\d+%\)/.test( t ) ), uploads.join( '\n' ) ).toBe( true );
	// The encode's progress, as the event stream brought it, before the end.
	const running = seen.filter( ( s ) => s.id === 'job-stage' && s.source === 'events' && s.state === 'running' && STAGES.includes( s.stage ) );
	expect( running.length, JSON.stringify( seen, null, 1 ) ).toBeGreaterThan( 0 );

	// The report.
	await expect( page.locator( '#report' ) ).toBeVisible();
	const nodes = SCENE.clusters * 6 * SCENE.perEdge ** 2 + SCENE.particles;
	await expect( page.locator( '#report-nodes' ) ).toHaveText( nodes.toLocaleString( 'en' ) );
	await expect( page.locator( '#report-frames' ) ).toHaveText( String( SCENE.frames ) );
	for ( const id of [ 'rbs', 'crbs', 'uns' ] ) await expect( page.locator( `#report-${id}` ) ).toHaveText( /^[\d,]+$/ );
	await expect( page.locator( '#report-bytes' ) ).toHaveText( /bytes\)$/ );
	await expect( page.locator( '#report-factor' ) ).toHaveText( /^\d+(\.\d)?×$/ );
	await expect( page.locator( '#report-error' ) ).toHaveText( /^\d/ );
	await expect( page.locator( '#report-seconds' ) ).toHaveText( / s$/ );

	// Playback of /v1/jobs/{id}/result.
	const player = page.locator( 'crb-player' );
	await player.scrollIntoViewIfNeeded();
	await expect( player ).toHaveAttribute( 'src', /^\/v1\/jobs\/[0-9a-f]{32}\/result$/ );
	const frames = await waitFrames( page, 5 );
	expect( frames.length ).toBeGreaterThanOrEqual( 5 );
	expect( await player.evaluate( ( p ) => p.frames ) ).toBe( SCENE.frames );

	// The shareable link: absolute, in the address bar too.
	const link = await page.locator( '#share-link' ).inputValue();
	const id = link.match( /\/\?job=([0-9a-f]{32})$/ )?.[ 1 ];
	expect( id, link ).toBeTruthy();
	expect( link ).toBe( `${server.url}/?job=${id}` );
	expect( page.url() ).toBe( link );
	await page.context().grantPermissions( [ 'clipboard-read', 'clipboard-write' ], { origin: server.url } );
	await page.getByRole( 'button', { name: 'Copy' } ).click();
	await expect( page.locator( '#copy-status' ) ).toHaveText( 'Copied.' );
	expect( await page.evaluate( () => navigator.clipboard.readText() ) ).toBe( link );
	// Listed among the recent jobs.
	await expect( page.locator( `#recent-list a[href="/?job=${id}"]` ) ).toContainText( 'done' );
	errors.check();

	// The link in a fresh context (no storage, no cache): the finished job, and it plays.
	const context = await browser.newContext( { viewport: { width: 390, height: 844 }, hasTouch: true } );
	try {

		const fresh = await context.newPage();
		const freshErrors = watchErrors( fresh );
		await recordPage( fresh );
		await fresh.goto( link );
		await expect( fresh.locator( '#job-id' ) ).toHaveText( id );
		await expect( fresh.locator( '#job-state' ) ).toHaveText( 'done' );
		await expect( fresh.locator( '#report-frames' ) ).toHaveText( String( SCENE.frames ) );
		await fresh.locator( 'crb-player' ).scrollIntoViewIfNeeded();
		expect( ( await waitFrames( fresh, 5 ) ).length ).toBeGreaterThanOrEqual( 5 );
		// A phone's width: nothing wider than the screen.
		expect( await fresh.evaluate( () => document.documentElement.scrollWidth ) ).toBeLessThanOrEqual( 390 );
		freshErrors.check();

	} finally {

		await context.close();

	}

} );

test( 'a bad upload (a text file named .npy, dropped on the page) shows the server\'s 422 message', async ( { page } ) => {

	const bad = path.join( tmp, 'notes.npy' );
	fs.writeFileSync( bad, 'this is a text file, not a .npy\n'.repeat( 10 ) );
	// The message the page must show: the server's own, asked for directly.
	const direct = await fetch( `${server.url}/v1/jobs?format=npy&eps_rel=0.001`, { method: 'POST', body: fs.readFileSync( bad ) } );
	expect( direct.status ).toBe( 422 );
	const { error } = await direct.json();
	expect( error ).toBeTruthy();

	// Dropped on the page this time (the first test picks its file).
	await page.goto( server.url + '/' );
	const dataTransfer = await page.evaluateHandle( ( text ) => {

		const dt = new DataTransfer();
		dt.items.add( new File( [ text ], 'notes.npy' ) );
		return dt;

	}, fs.readFileSync( bad, 'latin1' ) );
	await page.locator( '#drop-zone' ).dispatchEvent( 'dragenter', { dataTransfer } );
	await expect( page.locator( '#drop-overlay' ) ).toBeVisible();
	await page.locator( '#drop-zone' ).dispatchEvent( 'drop', { dataTransfer } );
	await expect( page.locator( '#drop-overlay' ) ).toBeHidden();
	await expect( page.locator( '#file-name' ) ).toContainText( 'notes.npy' );
	await page.getByRole( 'button', { name: 'Encode' } ).click();
	const alert = page.locator( '#form-error' );
	await expect( alert ).toBeVisible();
	await expect( alert ).toHaveText( error );
	await expect( page.locator( '#job' ) ).toBeHidden();
	expect( new URL( page.url() ).search ).toBe( '' );

} );

test( 'a scene the encoder rejects (a NaN): the job fails and the page shows the server\'s error, live and through the link', async ( { page } ) => {

	const nan = path.join( tmp, 'nan.npy' );
	const data = new Float32Array( 4 * 10 * 3 ).map( ( _, i ) => i * 0.01 );
	data[ 50 ] = NaN; // frame 1, node 6, y
	writeNpy( nan, data, [ 4, 10, 3 ] );
	await page.goto( server.url + '/' );
	await page.setInputFiles( '#file-input', nan );
	await page.getByRole( 'button', { name: 'Encode' } ).click();
	await expect( page.locator( '#job-state' ) ).toHaveText( 'failed', { timeout: 60_000 } );
	const error = page.locator( '#job-error' );
	await expect( error ).toBeVisible();
	await expect( error ).toContainText( 'NaN' );
	const message = await error.textContent();
	const id = new URL( page.url() ).searchParams.get( 'job' );
	const job = await ( await fetch( `${server.url}/v1/jobs/${id}` ) ).json();
	expect( message ).toBe( job.error );
	await expect( page.locator( 'crb-player' ) ).toHaveCount( 0 );

	await page.goto( `${server.url}/?job=${id}` );
	await expect( page.locator( '#job-state' ) ).toHaveText( 'failed' );
	await expect( page.locator( '#job-error' ) ).toHaveText( job.error );

} );

test( 'an upload over --max-upload shows the server\'s 413 message', async ( { page } ) => {

	const small = await startServer( [ '--max-upload', '100000' ] );
	try {

		await page.goto( small.url + '/' );
		await page.setInputFiles( '#file-input', sceneFile );
		await page.getByRole( 'button', { name: 'Encode' } ).click();
		const alert = page.locator( '#form-error' );
		await expect( alert ).toBeVisible();
		await expect( alert ).toContainText( '--max-upload' );
		await expect( page.locator( '#job' ) ).toBeHidden();

	} finally {

		await small.stop();

	}

} );

test( 'a server with --token: the page asks for the token, then uploads, follows and plays with it', async ( { page } ) => {

	test.setTimeout( 180_000 );
	const secure = await startServer( [ '--token', 'secret' ] );
	try {

		const errors = watchErrors( page );
		// The 401s the page answers by asking for the token are expected console noise.
		const unauthorized = [];
		page.on( 'response', ( r ) => { if ( r.status() === 401 ) unauthorized.push( r.url() ); } );
		const apiCalls = [];
		page.on( 'request', ( r ) => {

			if ( new URL( r.url() ).pathname.startsWith( '/v1/' ) ) apiCalls.push( { path: new URL( r.url() ).pathname, auth: r.headers().authorization ?? null } );

		} );
		await recordPage( page );
		await page.goto( secure.url + '/' );
		await expect( page.locator( '#token-form' ) ).toBeVisible();
		await expect( page.locator( '#recent-error' ) ).toContainText( 'token' );

		// A wrong token first: refused, asked again.
		await page.getByLabel( 'Token', { exact: true } ).fill( 'wrong' );
		await page.getByRole( 'button', { name: 'Use token' } ).click();
		await expect( page.locator( '#token-hint' ) ).toContainText( 'refused' );
		await expect( page.locator( '#token-form' ) ).toBeVisible();

		await page.getByLabel( 'Token', { exact: true } ).fill( 'secret' );
		await page.getByRole( 'button', { name: 'Use token' } ).click();
		await expect( page.locator( '#token-form' ) ).toBeHidden();
		await expect( page.locator( '#recent-empty' ) ).toBeVisible();
		expect( await page.evaluate( () => sessionStorage.getItem( 'crb-token' ) ) ).toBe( 'secret' );

		await page.setInputFiles( '#file-input', sceneFile );
		await page.getByRole( 'button', { name: 'Encode' } ).click();
		await expectDone( page );
		const seen = await page.evaluate( () => window.__seen );
		expect( seen.some( ( s ) => s.id === 'job-stage' && s.source === 'poll' ), JSON.stringify( seen, null, 1 ) ).toBe( true );
		// The player gets a blob: URL of the result, fetched with the token.
		await page.locator( 'crb-player' ).scrollIntoViewIfNeeded();
		await expect( page.locator( 'crb-player' ) ).toHaveAttribute( 'src', /^blob:/ );
		expect( ( await waitFrames( page, 5 ) ).length ).toBeGreaterThanOrEqual( 5 );

		const after = apiCalls.slice( apiCalls.findIndex( ( c ) => c.auth === 'Bearer secret' ) );
		expect( after.filter( ( c ) => c.path.endsWith( '/events' ) ), 'no event stream: it cannot send the token' ).toEqual( [] );
		expect( after.some( ( c ) => /^\/v1\/jobs\/[0-9a-f]{32}\/result$/.test( c.path ) && c.auth === 'Bearer secret' ) ).toBe( true );
		expect( after.some( ( c ) => /^\/v1\/jobs\/[0-9a-f]{32}$/.test( c.path ) && c.auth === 'Bearer secret' ) ).toBe( true );
		expect( unauthorized.length ).toBeGreaterThan( 0 );
		const unexpected = errors.errors.filter( ( e ) => ! /status of 401/.test( e ) );
		expect( unexpected, unexpected.join( '\n' ) ).toEqual( [] );

		// The shareable link in a reload of the tab (the token is kept for the tab) plays too.
		const link = await page.locator( '#share-link' ).inputValue();
		await page.goto( link );
		await expect( page.locator( '#token-form' ) ).toBeHidden();
		await expect( page.locator( '#job-state' ) ).toHaveText( 'done' );
		await expect( page.locator( 'crb-player' ) ).toHaveAttribute( 'src', /^blob:/ );

	} finally {

		await secure.stop();

	}

} );
