/**
 * crb-layout.js: the layout of the per-frame textures of the GPU rigid path, and the decoder's
 * "no RB" sentinel: one definition for the decoder worker (which fills the textures), CrbObject
 * (which uploads them and reads them back) and its vertex shader (`CrbLayout.glsl`, #defines
 * generated from the same numbers).
 *
 *     const rb = new Float32Array( CrbLayout.rbTexFloats( header.rbCount ) );   // worker and object
 *     shader.vertexShader = CrbLayout.glsl + shader.vertexShader;              // shaders
 *
 * Every row is under 2048 texels, WebGL2's minimum MAX_TEXTURE_SIZE, so any WebGL2 device takes
 * a row; only the row count depends on the scene.
 */

/** CrbDecoder.nodeRb()'s value for an unassigned node (decoder-wasm's `NO_RB`). */
const NO_RB = 0xffffffff;
/** RGBA32F texels per RB transform: the three rows of the 3×4 matrix [M | t]. */
const TEXELS_PER_RB = 3;
/** RBs per row of the transform texture: 1536 texels a row. */
const RB_PER_ROW = 512;
/** UNs per row of the UN position texture, one RGBA32F texel (xyz, w unused) each. */
const UN_PER_ROW = 1024;
/** Per-frame vertex normals (smooth shading of UN-bearing faces) per row, one RGBA32F texel each. */
const NORMAL_PER_ROW = 1024;
/** RBs per row of the RGBA8 per-RB colour texture. */
const RB_COLOR_PER_ROW = 1024;
/** Slots reach the shader as float attributes: integers are exact below 2^24. */
const MAX_EXACT_SLOT = 1 << 24;

const rows = ( count, perRow ) => Math.max( 1, Math.ceil( count / perRow ) );

const CrbLayout = {

	NO_RB, TEXELS_PER_RB, RB_PER_ROW, UN_PER_ROW, NORMAL_PER_ROW, RB_COLOR_PER_ROW, MAX_EXACT_SLOT,

	/** Rows of the RB transform texture for `rbCount` RBs (at least one). */
	rbRows: ( rbCount ) => rows( rbCount, RB_PER_ROW ),
	/** Rows of the UN position texture for `unCount` UNs (at least one). */
	unRows: ( unCount ) => rows( unCount, UN_PER_ROW ),
	/** Rows of the per-frame normal texture for `count` slotted vertices (at least one). */
	normRows: ( count ) => rows( count, NORMAL_PER_ROW ),
	/** Rows of the per-RB colour texture. */
	colorRows: ( rbCount ) => rows( rbCount, RB_COLOR_PER_ROW ),
	/** Floats in the RB transform texture (whole rows). */
	rbTexFloats: ( rbCount ) => rows( rbCount, RB_PER_ROW ) * RB_PER_ROW * TEXELS_PER_RB * 4,
	/** Floats in the UN position texture (whole rows). */
	unTexFloats: ( unCount ) => rows( unCount, UN_PER_ROW ) * UN_PER_ROW * 4,

	/** Floats in the per-frame normal texture (whole rows). */
	normTexFloats: ( count ) => rows( count, NORMAL_PER_ROW ) * NORMAL_PER_ROW * 4,

	/** The same numbers for GLSL, as #defines. */
	glsl: /* glsl */`
#define CRB_TEXELS_PER_RB ${TEXELS_PER_RB}
#define CRB_RB_TEXELS_PER_ROW ${RB_PER_ROW * TEXELS_PER_RB}
#define CRB_UN_PER_ROW ${UN_PER_ROW}
#define CRB_NORMAL_PER_ROW ${NORMAL_PER_ROW}
#define CRB_RB_COLOR_PER_ROW ${RB_COLOR_PER_ROW}
`,

};

export { CrbLayout };
