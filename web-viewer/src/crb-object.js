/**
 * crb-object.js: the three.js object that shows a `.crb` scene, one frame at a time.
 *
 * Two paths give the same picture:
 *
 * - GPU rigid path (default): `position` holds the reference (frame-0) positions and never
 *   changes; each node carries `aSlot`, its RB index (≥ 0) or −(UN index + 1). Per frame, only
 *   the RB transforms (3 RGBA32F texels per RB) and the UN positions (1 texel per UN) are
 *   uploaded as DataTextures, and the vertex shader computes `M·ref + t` or fetches the UN
 *   position. Main-thread work per frame is O(RBs + UNs), not O(nodes).
 * - CPU fallback: the worker reconstructs every node (`frameInto`) and the `position`
 *   attribute is replaced each frame. Used when the GPU path is unavailable (no vertex
 *   texture units, counts over the texture or float-exactness limits) or asked for (`?path=cpu`).
 *
 * Colours come from CrbPalette, computed on the CPU in both paths: per-RB RGBA8 texels for the
 * shader, per-node RGB8 for the fallback, so both show the same bytes.
 *
 * Meshes are shaded smooth by default (`setShading( 'flat' )` for the faceted look): on the GPU
 * path an RB vertex turns its reference normal with the RB's rotation and the vertices of
 * UN-bearing faces take this frame's normal from a texture (CrbNormals, in the worker); on the
 * CPU path the worker sends every vertex normal with the positions.
 *
 * The texture layouts are CrbLayout's (shared with the worker that fills them).
 */
import * as THREE from 'three';
import { CrbLayout } from './crb-layout.js';
import { CrbPalette } from './crb-palette.js';

const { NO_RB, TEXELS_PER_RB, RB_PER_ROW, UN_PER_ROW, NORMAL_PER_ROW, RB_COLOR_PER_ROW, MAX_EXACT_SLOT } = CrbLayout;

const GLSL_DECLARATIONS = CrbLayout.glsl + /* glsl */`
attribute float aSlot;
attribute float aNormSlot;
uniform highp sampler2D uRbTex;
uniform highp sampler2D uNormTex;
uniform highp sampler2D uUnTex;
uniform highp sampler2D uRbColor;
uniform int uPaletteMode;
uniform vec3 uUnColor;
`;

// Slot decoding, the RB's [M | t] rows, and colour: replaces <color_vertex>, which three runs
// before <beginnormal_vertex> and <begin_vertex>.
const GLSL_COLOR = /* glsl */`
int crbSlot = int( floor( aSlot + 0.5 ) );
vec4 crbR0 = vec4( 0.0 ), crbR1 = vec4( 0.0 ), crbR2 = vec4( 0.0 );
if ( crbSlot >= 0 ) {
	int texel = crbSlot * CRB_TEXELS_PER_RB;
	ivec2 at = ivec2( texel % CRB_RB_TEXELS_PER_ROW, texel / CRB_RB_TEXELS_PER_ROW );
	crbR0 = texelFetch( uRbTex, at, 0 );
	crbR1 = texelFetch( uRbTex, at + ivec2( 1, 0 ), 0 );
	crbR2 = texelFetch( uRbTex, at + ivec2( 2, 0 ), 0 );
}
#include <color_vertex>
if ( uPaletteMode == 1 ) {
	vColor.rgb = crbSlot >= 0
		? texelFetch( uRbColor, ivec2( crbSlot % CRB_RB_COLOR_PER_ROW, crbSlot / CRB_RB_COLOR_PER_ROW ), 0 ).rgb
		: uUnColor;
}
`;

// Colours are sRGB bytes (files store them so; the palette is picked so); three.js lights in
// linear sRGB, so both paths decode them here, after whichever colour was chosen.
const GLSL_SRGB_TO_LINEAR = /* glsl */`
vColor.rgb = mix( pow( vColor.rgb * 0.9478672986 + 0.0521327014, vec3( 2.4 ) ), vColor.rgb * 0.0773993808, vec3( lessThanEqual( vColor.rgb, vec3( 0.04045 ) ) ) );
`;

// Smooth normals: this frame's normal for vertices of UN-bearing faces, else the reference
// normal turned with the RB (M is a rotation: no inverse transpose needed).
const GLSL_BEGIN_NORMAL = /* glsl */`
vec3 objectNormal = normal;
int crbNorm = int( floor( aNormSlot + 0.5 ) );
if ( crbNorm >= 0 ) objectNormal = texelFetch( uNormTex, ivec2( crbNorm % CRB_NORMAL_PER_ROW, crbNorm / CRB_NORMAL_PER_ROW ), 0 ).xyz;
else if ( crbSlot >= 0 ) objectNormal = vec3( dot( crbR0.xyz, normal ), dot( crbR1.xyz, normal ), dot( crbR2.xyz, normal ) );
`;

// Rigid reconstruction: x = M·ref + t for RB nodes, the stored position for UNs.
const GLSL_BEGIN = /* glsl */`
vec3 transformed;
if ( crbSlot >= 0 ) {
	transformed = vec3( dot( crbR0.xyz, position ) + crbR0.w, dot( crbR1.xyz, position ) + crbR1.w, dot( crbR2.xyz, position ) + crbR2.w );
} else {
	int u = - crbSlot - 1;
	transformed = texelFetch( uUnTex, ivec2( u % CRB_UN_PER_ROW, u / CRB_UN_PER_ROW ), 0 ).xyz;
}
`;

function floatTexture( data, width, height ) {

	const t = new THREE.DataTexture( data, width, height, THREE.RGBAFormat, THREE.FloatType );
	t.minFilter = t.magFilter = THREE.NearestFilter;
	t.generateMipmaps = false;
	t.needsUpdate = true;
	return t;

}

class CrbObject {

	/**
	 * @param {object} header the decoder header
	 * @param {object} staticData from the worker: positions, nodeRb, unNodes, slot, faces, colors,
	 *   rbBounds, and for meshes normals, normSlot, normCount
	 * @param {{gpu?: boolean, maxTextureSize?: number, vertexTextures?: boolean}} options
	 */
	constructor( header, staticData, options = {} ) {

		this.header = header;
		this._static = staticData;
		this.isMesh = !! staticData.faces;
		const rbRows = CrbLayout.rbRows( header.rbCount );
		const unRows = CrbLayout.unRows( header.unCount );
		const colorRows = CrbLayout.colorRows( header.rbCount );
		const normRows = CrbLayout.normRows( staticData.normCount ?? 0 );
		const maxTex = options.maxTextureSize ?? 2048;
		this.gpuReason = null;
		if ( options.gpu === false ) this.gpuReason = 'asked for the CPU path';
		else if ( options.vertexTextures === false ) this.gpuReason = 'no vertex texture units';
		else if ( Math.max( rbRows, unRows, colorRows, normRows ) > maxTex ) this.gpuReason = 'too many RBs or UNs for one texture';
		else if ( header.rbCount >= MAX_EXACT_SLOT || header.unCount >= MAX_EXACT_SLOT ) this.gpuReason = 'over 2^24 RBs or UNs';
		/** Whether the GPU rigid path is in use. */
		this.useGpu = this.gpuReason === null;
		this.colorMode = 'original';
		this.shading = 'smooth';
		this._rbCrb = null;
		this._frame = null; // the last applied frame message (its arrays are in use)

		const geometry = new THREE.BufferGeometry();
		// GPU path: the reference positions, fixed. CPU path: replaced by every frame.
		const position = new THREE.BufferAttribute( new Float32Array( staticData.positions ), 3 );
		if ( ! this.useGpu ) position.setUsage( THREE.DynamicDrawUsage );
		geometry.setAttribute( 'position', position );
		this._originalColors = CrbPalette.originalColors( header.nodes, staticData.colors, staticData.positions, this.isMesh );
		const color = new THREE.BufferAttribute( new Uint8Array( this._originalColors ), 3, true );
		if ( ! this.useGpu ) color.setUsage( THREE.DynamicDrawUsage );
		geometry.setAttribute( 'color', color );
		if ( this.useGpu ) geometry.setAttribute( 'aSlot', new THREE.BufferAttribute( staticData.slot, 1 ) );
		if ( this.isMesh ) {

			geometry.setIndex( new THREE.BufferAttribute( staticData.faces, 1 ) );
			// GPU path: the reference normals, turned in the shader. CPU path: every frame's.
			const normal = new THREE.BufferAttribute( new Float32Array( staticData.normals ), 3 );
			if ( this.useGpu ) geometry.setAttribute( 'aNormSlot', new THREE.BufferAttribute( staticData.normSlot, 1 ) );
			else normal.setUsage( THREE.DynamicDrawUsage );
			geometry.setAttribute( 'normal', normal );

		}

		const lo = new THREE.Vector3().fromArray( header.bboxMin );
		const hi = new THREE.Vector3().fromArray( header.bboxMax );
		// The bounding box covers every frame, so one sphere holds for the whole animation.
		geometry.boundingBox = new THREE.Box3( lo, hi );
		geometry.boundingSphere = geometry.boundingBox.getBoundingSphere( new THREE.Sphere() );
		this.geometry = geometry;

		this._rbColorData = new Uint8Array( colorRows * RB_COLOR_PER_ROW * 4 );
		this._uniforms = {
			uRbTex: { value: floatTexture( new Float32Array( CrbLayout.rbTexFloats( header.rbCount ) ), RB_PER_ROW * TEXELS_PER_RB, rbRows ) },
			uUnTex: { value: floatTexture( new Float32Array( CrbLayout.unTexFloats( header.unCount ) ), UN_PER_ROW, unRows ) },
			uNormTex: { value: floatTexture( new Float32Array( CrbLayout.normTexFloats( staticData.normCount ?? 0 ) ), NORMAL_PER_ROW, normRows ) },
			uRbColor: { value: new THREE.DataTexture( this._rbColorData, RB_COLOR_PER_ROW, colorRows, THREE.RGBAFormat, THREE.UnsignedByteType ) },
			uPaletteMode: { value: 0 },
			uUnColor: { value: new THREE.Color() },
		};
		this._uniforms.uRbColor.value.needsUpdate = true;

		const diag = lo.distanceTo( hi ) || 1;
		/** World-space size of a point: about the mean spacing of nodes filling the box. */
		this.pointSize = diag / Math.cbrt( header.nodes ) * 0.35;
		this.object = new THREE.Group();
		this.materials = [];
		this._geometries = [ geometry ];
		if ( this.isMesh ) {

			// flatShading (the 'flat' option) takes normals from screen-space derivatives instead.
			this._meshMaterial = this._prepare( new THREE.MeshLambertMaterial( { vertexColors: true, flatShading: false, side: THREE.DoubleSide } ) );
			this.object.add( new THREE.Mesh( geometry, this._meshMaterial ) );

		}

		// Nodes no triangle uses (all of them in a point scene) are drawn as points. A mesh file
		// may mix both (the demo: a sheet mesh beside rigid point clouds and particles).
		const loose = this.isMesh ? this._looseNodes( staticData.faces, header.nodes ) : undefined;
		if ( loose !== null ) {

			let pointsGeometry = geometry;
			if ( this.isMesh ) {

				// Shares the attributes (uploaded once); only the index differs.
				pointsGeometry = new THREE.BufferGeometry();
				for ( const name of Object.keys( geometry.attributes ) ) pointsGeometry.setAttribute( name, geometry.getAttribute( name ) );
				pointsGeometry.setIndex( new THREE.BufferAttribute( loose, 1 ) );
				pointsGeometry.boundingBox = geometry.boundingBox;
				pointsGeometry.boundingSphere = geometry.boundingSphere;
				this._geometries.push( pointsGeometry );

			}

			this._pointsMaterial = this._prepare( new THREE.PointsMaterial( { vertexColors: true, size: this.pointSize, sizeAttenuation: true } ), true );
			this.object.add( new THREE.Points( pointsGeometry, this._pointsMaterial ) );

		}

		this.object.visible = false; // until the first frame arrives
		this.object.name = 'crb';
		this._pointsMaterial = this._pointsMaterial ?? null;

	}

	/** What the worker must decode for the next frame on this path and colour mode. */
	wants() {

		return { gpu: this.useGpu, cpu: ! this.useGpu, crb: this.colorMode === 'crb', normals: this.shading === 'smooth' }; // (the worker sends none for a point scene)

	}

	/** Chooses a colour mode ('original', 'rb', 'crb', 'un'). Chainable. */
	setColorMode( mode ) {

		if ( ! CrbPalette.modes.includes( mode ) ) throw new Error( 'crb-object: unknown colour mode ' + mode );
		this.colorMode = mode;
		if ( mode !== 'crb' ) this._rbCrb = null;
		this._updateColors();
		return this;

	}

	/** 'smooth' (per-frame vertex normals) or 'flat' (faceted) shading of meshes. Chainable. */
	setShading( shading ) {

		if ( shading !== 'smooth' && shading !== 'flat' ) throw new Error( 'crb-object: unknown shading ' + shading );
		this.shading = shading;
		if ( this._meshMaterial ) {

			this._meshMaterial.flatShading = shading === 'flat';
			this._meshMaterial.needsUpdate = true;

		}

		return this;

	}

	/** Sets the world-space point size (point scenes). Chainable. */
	setPointSize( size ) {

		this.pointSize = size;
		if ( this._pointsMaterial ) this._pointsMaterial.size = size;
		return this;

	}

	/**
	 * Shows a frame message from the worker. Returns the previous message, whose arrays are
	 * free again (hand them to CrbLoader.recycle).
	 */
	applyFrame( frame ) {

		const previous = this._frame;
		// Normals come only in smooth shading; without them the previous ones stay in use.
		if ( previous && ! frame.normals ) {

			frame.normals = previous.normals;
			previous.normals = null;

		}

		if ( this.useGpu ) {

			this._setTextureData( this._uniforms.uRbTex.value, frame.rbTex );
			this._setTextureData( this._uniforms.uUnTex.value, frame.unTex );
			this._setTextureData( this._uniforms.uNormTex.value, frame.normals );

		} else {

			const position = this.geometry.getAttribute( 'position' );
			position.array = frame.positions;
			position.needsUpdate = true;
			if ( frame.normals ) {

				const normal = this.geometry.getAttribute( 'normal' );
				normal.array = frame.normals;
				normal.needsUpdate = true;

			}

		}

		if ( frame.rbCrb ) this._rbCrb = frame.rbCrb;
		this._frame = frame;
		if ( this.colorMode === 'crb' ) this._updateColors();
		this.object.visible = true;
		if ( previous && previous.rbCrb && previous.rbCrb === this._rbCrb ) previous.rbCrb = null;
		return previous;

	}

	/**
	 * The node positions this object shows now (nodes×3). CPU path: the attribute itself.
	 * GPU path: what the vertex shader computes, evaluated here in binary32 in the shader's
	 * order ((m0·x + m1·y) + m2·z) + t (the decoder's order; a GPU may fuse, within an ulp).
	 * For tests and inspection; O(nodes).
	 */
	currentPositions() {

		if ( ! this.useGpu ) return new Float32Array( this.geometry.getAttribute( 'position' ).array );
		const f = Math.fround;
		const ref = this._static.positions;
		const slot = this._static.slot;
		const rb = this._uniforms.uRbTex.value.image.data;
		const un = this._uniforms.uUnTex.value.image.data;
		const out = new Float32Array( this.header.nodes * 3 );
		for ( let i = 0; i < this.header.nodes; i ++ ) {

			const s = slot[ i ];
			const x = ref[ i * 3 ], y = ref[ i * 3 + 1 ], z = ref[ i * 3 + 2 ];
			if ( s >= 0 ) {

				for ( let r = 0; r < 3; r ++ ) {

					const m = ( s * TEXELS_PER_RB + r ) * 4;
					out[ i * 3 + r ] = f( f( f( f( rb[ m ] * x ) + f( rb[ m + 1 ] * y ) ) + f( rb[ m + 2 ] * z ) ) + rb[ m + 3 ] );

				}

			} else {

				const u = - s - 1;
				out[ i * 3 ] = un[ u * 4 ]; out[ i * 3 + 1 ] = un[ u * 4 + 1 ]; out[ i * 3 + 2 ] = un[ u * 4 + 2 ];

			}

		}

		return out;

	}

	/**
	 * The bounding box of what this object shows now, into `box`. GPU path: each RB's reference
	 * box turned with its transform (|M|·half-extent about the turned centre: a box that holds
	 * the turned one) and the UN positions, O(RBs + UNs). CPU path: every node, O(nodes).
	 */
	currentBounds( box ) {

		box.makeEmpty();
		const v = new THREE.Vector3();
		if ( ! this.useGpu ) {

			const p = this.geometry.getAttribute( 'position' ).array;
			for ( let i = 0; i < p.length; i += 3 ) box.expandByPoint( v.set( p[ i ], p[ i + 1 ], p[ i + 2 ] ) );
			return box;

		}

		const rb = this._uniforms.uRbTex.value.image.data;
		const b = this._static.rbBounds;
		const c = [ 0, 0, 0 ], h = [ 0, 0, 0 ];
		for ( let r = 0; r < this.header.rbCount; r ++ ) {

			if ( b[ r * 6 ] > b[ r * 6 + 3 ] ) continue; // an RB without nodes
			for ( let k = 0; k < 3; k ++ ) {

				c[ k ] = ( b[ r * 6 + k ] + b[ r * 6 + 3 + k ] ) / 2;
				h[ k ] = ( b[ r * 6 + 3 + k ] - b[ r * 6 + k ] ) / 2;

			}

			for ( let k = 0; k < 3; k ++ ) {

				const m = ( r * TEXELS_PER_RB + k ) * 4;
				const centre = rb[ m ] * c[ 0 ] + rb[ m + 1 ] * c[ 1 ] + rb[ m + 2 ] * c[ 2 ] + rb[ m + 3 ];
				const half = Math.abs( rb[ m ] ) * h[ 0 ] + Math.abs( rb[ m + 1 ] ) * h[ 1 ] + Math.abs( rb[ m + 2 ] ) * h[ 2 ];
				box.min.setComponent( k, Math.min( box.min.getComponent( k ), centre - half ) );
				box.max.setComponent( k, Math.max( box.max.getComponent( k ), centre + half ) );

			}

		}

		const un = this._uniforms.uUnTex.value.image.data;
		for ( let u = 0; u < this.header.unCount; u ++ ) box.expandByPoint( v.set( un[ u * 4 ], un[ u * 4 + 1 ], un[ u * 4 + 2 ] ) );
		return box;

	}

	/** Frees GPU resources. */
	dispose() {

		for ( const g of this._geometries ) g.dispose();
		for ( const m of this.materials ) m.dispose();
		for ( const u of [ 'uRbTex', 'uUnTex', 'uNormTex', 'uRbColor' ] ) this._uniforms[ u ].value.dispose();
		this._frame = null;

	}

	/** Hooks the GPU rigid reconstruction into a built-in material's vertex shader. */
	_prepare( material, round = false ) {

		this.materials.push( material );
		material.onBeforeCompile = ( shader ) => {

			// Round points: drop the corners of each point sprite (both paths).
			if ( round ) shader.fragmentShader = shader.fragmentShader.replace( 'void main() {', 'void main() {\n\tif ( length( gl_PointCoord - 0.5 ) > 0.5 ) discard;' );
			if ( ! this.useGpu ) {

				shader.vertexShader = shader.vertexShader.replace( '#include <color_vertex>', '#include <color_vertex>\n' + GLSL_SRGB_TO_LINEAR );
				return;

			}

			Object.assign( shader.uniforms, this._uniforms );
			shader.vertexShader = shader.vertexShader
				.replace( '#include <common>', '#include <common>\n' + GLSL_DECLARATIONS )
				.replace( '#include <color_vertex>', GLSL_COLOR + GLSL_SRGB_TO_LINEAR )
				.replace( '#include <beginnormal_vertex>', GLSL_BEGIN_NORMAL )
				.replace( '#include <begin_vertex>', GLSL_BEGIN );

		};
		material.customProgramCacheKey = () => ( this.useGpu ? 'crb-gpu-rigid' : 'crb-cpu' ) + ( round ? '-round' : '' );
		return material;

	}

	/** Nodes no face uses, as a Uint32Array index; null when there are none. */
	_looseNodes( faces, nodes ) {

		const used = new Uint8Array( nodes );
		for ( let i = 0; i < faces.length; i ++ ) used[ faces[ i ] ] = 1;
		let count = 0;
		for ( let i = 0; i < nodes; i ++ ) count += 1 - used[ i ];
		if ( count === 0 ) return null;
		const loose = new Uint32Array( count );
		for ( let i = 0, k = 0; i < nodes; i ++ ) if ( ! used[ i ] ) loose[ k ++ ] = i;
		return loose;

	}

	_setTextureData( texture, data ) {

		if ( ! data ) return;
		texture.image.data = data;
		texture.needsUpdate = true;

	}

	_updateColors() {

		const mode = this.colorMode;
		const u = this._uniforms;
		const unColor = CrbPalette.unColor( mode );
		// Raw bytes / 255, as the colour attribute and the RGBA8 texture reach the shader.
		u.uUnColor.value.setRGB( unColor[ 0 ] / 255, unColor[ 1 ] / 255, unColor[ 2 ] / 255, THREE.LinearSRGBColorSpace );
		if ( mode !== 'original' ) {

			CrbPalette.fillRbColors( mode, this.header.rbCount, this._rbCrb, this._rbColorData );
			u.uRbColor.value.needsUpdate = true;

		}

		u.uPaletteMode.value = mode === 'original' ? 0 : 1;
		if ( this.useGpu ) return;
		// CPU fallback: the same bytes, per node. O(nodes), on mode change and per frame in 'crb'.
		const color = this.geometry.getAttribute( 'color' );
		const out = color.array;
		if ( mode === 'original' ) {

			out.set( this._originalColors );

		} else {

			const nodeRb = this._static.nodeRb;
			const c = this._rbColorData;
			for ( let i = 0; i < this.header.nodes; i ++ ) {

				const rb = nodeRb[ i ];
				if ( rb === NO_RB ) {

					out[ i * 3 ] = unColor[ 0 ]; out[ i * 3 + 1 ] = unColor[ 1 ]; out[ i * 3 + 2 ] = unColor[ 2 ];

				} else {

					out[ i * 3 ] = c[ rb * 4 ]; out[ i * 3 + 1 ] = c[ rb * 4 + 1 ]; out[ i * 3 + 2 ] = c[ rb * 4 + 2 ];

				}

			}

		}

		color.needsUpdate = true;

	}

}

export { CrbObject };
