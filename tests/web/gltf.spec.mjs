// glTF export (`crb export demo.crb -o demo.glb`): the Khronos glTF-Validator finds no errors
// in it, and three.js plays it: GLTFLoader loads it, its AnimationMixer is stepped to several
// keyframes, every vertex is skinned on the CPU (SkinnedMesh.getVertexPosition, which applies
// the bone transforms) and compared with the native decode of the same frames. The same for
// `crb export --meshopt` (EXT_meshopt_compression), loaded through three.js's MeshoptDecoder,
// and for Babylon.js's glTF loader, whose CPU skinning runs in Node (NullEngine).
import { test, expect } from '@playwright/test';
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import validator from 'gltf-validator';
import { DEFAULT_DIR, ROOT, nativeFrames } from './fixtures.mjs';
import { watchErrors } from './helpers.mjs';

const CRB = path.join( ROOT, 'target', 'release', 'crb' );
const GLB = path.join( DEFAULT_DIR, 'demo.glb' );
const GLB_MESHOPT = path.join( DEFAULT_DIR, 'demo-meshopt.glb' );
const GLTF = path.join( DEFAULT_DIR, 'gltf-sidecar', 'demo.gltf' );
const EPS = 0.01; // the fixture's ε (fixtures.mjs: crb demo --eps 0.01)

// A page on the viewer's origin with an import map for three.js and its addons.
const PAGE = `<!DOCTYPE html><html><head><meta charset="utf-8"><link rel="icon" href="data:,">
<script type="importmap">{"imports":{"three":"/vendor/three/build/three.module.js","three/addons/":"/vendor/three/examples/jsm/"}}</script>
</head><body></body></html>`;

test.beforeAll( () => {

	// Quick when up to date; the fixtures may have been reused from an older build.
	execFileSync( 'cargo', [ 'build', '--release', '--locked', '--quiet', '-p', 'crb-cli', '--bin', 'crb' ], { cwd: ROOT, stdio: [ 'ignore', 'inherit', 'inherit' ] } );
	execFileSync( CRB, [ 'export', path.join( DEFAULT_DIR, 'demo.crb' ), '-o', GLB ], { cwd: ROOT, stdio: [ 'ignore', 'ignore', 'inherit' ] } );
	execFileSync( CRB, [ 'export', path.join( DEFAULT_DIR, 'demo.crb' ), '-o', GLB_MESHOPT, '--meshopt' ], { cwd: ROOT, stdio: [ 'ignore', 'ignore', 'inherit' ] } );
	fs.mkdirSync( path.dirname( GLTF ), { recursive: true } );
	execFileSync( CRB, [ 'export', path.join( DEFAULT_DIR, 'demo.crb' ), '-o', GLTF ], { cwd: ROOT, stdio: [ 'ignore', 'ignore', 'inherit' ] } );

} );

async function validate( file ) {

	const report = await validator.validateBytes( new Uint8Array( fs.readFileSync( file ) ), {
		uri: path.basename( file ),
		maxIssues: 100,
		externalResourceFunction: ( uri ) => Promise.resolve( new Uint8Array( fs.readFileSync( path.join( path.dirname( file ), decodeURIComponent( uri ) ) ) ) ),
	} );
	return report;

}

test( 'the exported .glb, .gltf + .bin and --meshopt .glb pass the Khronos glTF-Validator with no errors or warnings', async () => {

	expect( fs.statSync( GLB_MESHOPT ).size ).toBeLessThan( fs.statSync( GLB ).size );
	for ( const file of [ GLB, GLTF, GLB_MESHOPT ] ) {

		const report = await validate( file );
		const messages = report.issues.messages.map( ( m ) => `${m.severity} ${m.code} ${m.pointer ?? ''}: ${m.message}` ).join( '\n' );
		expect( report.issues.numErrors, messages ).toBe( 0 );
		expect( report.issues.numWarnings, messages ).toBe( 0 );
		expect( report.info.animationCount ).toBe( 1 );
		expect( report.info.hasSkins ).toBe( true );

	}

} );

for ( const [ name, url, meshopt ] of [ [ 'demo.glb', '/data/demo.glb', false ], [ 'demo-meshopt.glb (EXT_meshopt_compression)', '/data/demo-meshopt.glb', true ] ] ) test( `three.js GLTFLoader + AnimationMixer skin every vertex of ${name} to the native decode, within ε`, async ( { page } ) => {

	const errors = watchErrors( page );
	await page.route( '**/gltf-check.html', ( route ) => route.fulfill( { contentType: 'text/html', body: PAGE } ) );
	await page.goto( '/gltf-check.html' );
	const nat = nativeFrames( DEFAULT_DIR, 'demo' );
	const frames = [ 0, 1, 17, Math.floor( nat.frames / 2 ), nat.frames - 1 ];
	const result = await page.evaluate( async ( { url, frames, meshopt } ) => {

		const THREE = await import( 'three' );
		const { GLTFLoader } = await import( 'three/addons/loaders/GLTFLoader.js' );
		const loader = new GLTFLoader();
		if ( meshopt ) loader.setMeshoptDecoder( ( await import( 'three/addons/libs/meshopt_decoder.module.js' ) ).MeshoptDecoder );
		const gltf = await loader.loadAsync( url );
		let mesh = null;
		gltf.scene.traverse( ( o ) => {

			if ( o.isSkinnedMesh ) mesh = o;

		} );
		const clip = gltf.animations[ 0 ];
		const mixer = new THREE.AnimationMixer( gltf.scene );
		// Played once and held: a repeating action would wrap the last key's time to 0.
		mixer.clipAction( clip ).setLoop( THREE.LoopOnce, 1 ).play().clampWhenFinished = true;
		const times = clip.tracks[ 0 ].times;
		const count = mesh.geometry.attributes.position.count;
		const v = new THREE.Vector3();
		const out = [];
		for ( const f of frames ) {

			mixer.setTime( times[ f ] );
			gltf.scene.updateMatrixWorld( true );
			mesh.skeleton.update();
			const pos = new Array( count * 3 );
			for ( let i = 0; i < count; i ++ ) {

				mesh.getVertexPosition( i, v ).applyMatrix4( mesh.matrixWorld );
				pos[ i * 3 ] = v.x; pos[ i * 3 + 1 ] = v.y; pos[ i * 3 + 2 ] = v.z;

			}

			out.push( pos );

		}

		return { out, count, keys: times.length, duration: clip.duration, bones: mesh.skeleton.bones.length, hasColor: !! mesh.geometry.attributes.color };

	}, { url, frames, meshopt } );

	expect( result.count ).toBe( nat.nodes );
	expect( result.keys ).toBe( nat.frames );
	expect( result.hasColor ).toBe( true );
	let worst = 0, at = null;
	frames.forEach( ( f, k ) => {

		const want = nat.data.subarray( f * nat.nodes * 3, ( f + 1 ) * nat.nodes * 3 );
		const got = result.out[ k ];
		for ( let i = 0; i < nat.nodes; i ++ ) {

			const d = Math.hypot( got[ i * 3 ] - want[ i * 3 ], got[ i * 3 + 1 ] - want[ i * 3 + 1 ], got[ i * 3 + 2 ] - want[ i * 3 + 2 ] );
			if ( ! ( d <= worst ) ) {

				worst = d; at = { frame: f, node: i };

			}

		}

	} );
	console.log( `three.js skin vs native decode: max distance ${worst} over frames ${frames.join( ', ' )}` );
	// Float rounding only: the skin reproduces the decoder's transforms. ε is the hard limit.
	expect( worst, `worst at ${JSON.stringify( at )}` ).toBeLessThan( 1e-4 );
	expect( worst ).toBeLessThan( EPS );
	errors.check();

} );

test( 'Babylon.js (NullEngine, its glTF loader) skins every vertex of demo.glb to the native decode, within ε', async () => {

	// Babylon evaluates the skin on the CPU for getPositionData(applySkeleton): no WebGL needed.
	const BABYLON = await import( '@babylonjs/core' );
	await import( '@babylonjs/loaders/glTF/index.js' );
	const engine = new BABYLON.NullEngine();
	const scene = new BABYLON.Scene( engine );
	new BABYLON.FreeCamera( 'camera', new BABYLON.Vector3( 0, 0, - 10 ), scene );
	const container = await BABYLON.LoadAssetContainerAsync( new Uint8Array( fs.readFileSync( GLB ) ), scene, { pluginExtension: '.glb' } );
	container.addAllToScene();
	const nat = nativeFrames( DEFAULT_DIR, 'demo' );
	const meshes = scene.meshes.filter( ( m ) => m.skeleton );
	expect( meshes.length ).toBe( 2 ); // the triangles and the points primitive
	const group = scene.animationGroups[ 0 ];
	const fps = group.targetedAnimations[ 0 ].animation.framePerSecond;
	// Babylon puts the glTF scene under __root__, which turns it left-handed: undo that.
	const toGltf = scene.getMeshByName( '__root__' ).computeWorldMatrix( true ).clone().invert();
	let worst = 0;
	group.start( false, 1, group.from, group.to );
	group.pause();
	for ( const f of [ 0, 1, 17, Math.floor( nat.frames / 2 ), nat.frames - 1 ] ) {

		group.goToFrame( f / 30 * fps );
		scene.render();
		const want = nat.data.subarray( f * nat.nodes * 3, ( f + 1 ) * nat.nodes * 3 );
		for ( const mesh of meshes ) {

			const local = mesh.getPositionData( true, true );
			const world = mesh.computeWorldMatrix( true ).multiply( toGltf );
			expect( local.length ).toBe( nat.nodes * 3 );
			const v = new BABYLON.Vector3();
			for ( let i = 0; i < nat.nodes; i ++ ) {

				BABYLON.Vector3.TransformCoordinatesFromFloatsToRef( local[ i * 3 ], local[ i * 3 + 1 ], local[ i * 3 + 2 ], world, v );
				const d = Math.hypot( v.x - want[ i * 3 ], v.y - want[ i * 3 + 1 ], v.z - want[ i * 3 + 2 ] );
				if ( ! ( d <= worst ) ) worst = d;

			}

		}

	}

	engine.dispose();
	console.log( `Babylon.js skin vs native decode: max distance ${worst}` );
	expect( worst ).toBeLessThan( 1e-4 );
	expect( worst ).toBeLessThan( EPS );

} );
