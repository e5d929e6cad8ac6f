/**
 * crb-normals.js: per-frame vertex normals of a mesh file, for smooth shading. Runs in the
 * decoder worker.
 *
 * - Every vertex gets its reference (frame-0) normal: area-weighted face normals, summed.
 * - GPU rigid path: a vertex of an RB turns its reference normal with the RB's rotation (in the
 *   shader). That is exact only while all its faces move with it; the vertices of the faces that
 *   hold an unassigned node (UN-bearing faces: the deforming part) are recomputed per frame
 *   from their faces' current corners, here, and uploaded by "normal slot" (CrbLayout).
 *   Work per frame: O(faces around those vertices), not O(faces).
 * - CPU path: every vertex, from the frame's positions (`vertexNormals`), O(faces).
 */
import { CrbLayout } from './crb-layout.js';

/** Adds each face's (area-weighted) normal to its corners' sums in `out`, for the listed faces. */
function accumulate( faces, faceList, pos, out ) {

	for ( let k = 0; k < faceList.length; k ++ ) {

		const f = faceList[ k ] * 3;
		const a = faces[ f ] * 3, b = faces[ f + 1 ] * 3, c = faces[ f + 2 ] * 3;
		const ux = pos[ b ] - pos[ a ], uy = pos[ b + 1 ] - pos[ a + 1 ], uz = pos[ b + 2 ] - pos[ a + 2 ];
		const vx = pos[ c ] - pos[ a ], vy = pos[ c + 1 ] - pos[ a + 1 ], vz = pos[ c + 2 ] - pos[ a + 2 ];
		const nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
		for ( const v of [ a, b, c ] ) {

			out[ v ] += nx; out[ v + 1 ] += ny; out[ v + 2 ] += nz;

		}

	}

}

function normalize( out, i ) {

	const l = Math.hypot( out[ i ], out[ i + 1 ], out[ i + 2 ] ) || 1;
	out[ i ] /= l; out[ i + 1 ] /= l; out[ i + 2 ] /= l;

}

const allFaces = ( count ) => {

	const list = new Uint32Array( count );
	for ( let i = 0; i < count; i ++ ) list[ i ] = i;
	return list;

};

class CrbNormals {

	/**
	 * @param {Uint32Array} faces triangles, 3 node indices each
	 * @param {Float32Array} reference frame-0 positions, nodes×3
	 * @param {Float32Array} slot per node: RB index, or −(UN index + 1)
	 */
	constructor( faces, reference, slot ) {

		const nodes = slot.length;
		const faceCount = faces.length / 3;
		this._faces = faces;
		this._reference = reference;
		this._slot = slot;
		this._all = allFaces( faceCount );
		/** Reference vertex normals, nodes×3 (the `normal` attribute of the GPU path). */
		this.reference = CrbNormals.vertexNormals( faces, reference, new Float32Array( nodes * 3 ), this._all );

		// Vertices of UN-bearing faces get a normal slot; their faces (all of them) are redone.
		const dynamic = new Uint8Array( nodes );
		for ( let f = 0; f < faceCount; f ++ ) {

			const a = faces[ f * 3 ], b = faces[ f * 3 + 1 ], c = faces[ f * 3 + 2 ];
			if ( slot[ a ] < 0 || slot[ b ] < 0 || slot[ c ] < 0 ) dynamic[ a ] = dynamic[ b ] = dynamic[ c ] = 1;

		}

		/** Per node: its normal slot (index into the per-frame normals), or −1. */
		this.normSlot = new Float32Array( nodes ).fill( - 1 );
		const vertices = [];
		for ( let i = 0; i < nodes; i ++ ) if ( dynamic[ i ] ) this.normSlot[ i ] = vertices.push( i ) - 1;
		/** Node index of each normal slot. */
		this.vertices = Uint32Array.from( vertices );
		const touched = [];
		const needed = new Uint8Array( nodes );
		for ( let f = 0; f < faceCount; f ++ ) {

			const a = faces[ f * 3 ], b = faces[ f * 3 + 1 ], c = faces[ f * 3 + 2 ];
			if ( dynamic[ a ] || dynamic[ b ] || dynamic[ c ] ) {

				touched.push( f );
				needed[ a ] = needed[ b ] = needed[ c ] = 1;

			}

		}

		this._touched = Uint32Array.from( touched );
		const corners = [];
		for ( let i = 0; i < nodes; i ++ ) if ( needed[ i ] ) corners.push( i );
		this._corners = Uint32Array.from( corners );
		this._pos = new Float32Array( nodes * 3 );
		this._sum = new Float32Array( nodes * 3 );

	}

	/** Floats in the per-frame normal texture (whole rows). */
	get texFloats() {

		return CrbLayout.normTexFloats( this.vertices.length );

	}

	/**
	 * The GPU path's per-frame normals: the slotted vertices' normals at the frame given by its
	 * RB transforms (`rb`, 12 floats per RB) and UN positions (`un`, 3 per UN), written as
	 * RGBA32F texels into `out`. Returns `out`.
	 */
	gpuFrame( rb, un, out ) {

		const ref = this._reference, slot = this._slot, pos = this._pos, sum = this._sum;
		for ( const i of this._corners ) {

			const s = slot[ i ], p = i * 3;
			if ( s >= 0 ) {

				const m = s * 12;
				for ( let r = 0; r < 3; r ++ ) pos[ p + r ] = rb[ m + r * 4 ] * ref[ p ] + rb[ m + r * 4 + 1 ] * ref[ p + 1 ] + rb[ m + r * 4 + 2 ] * ref[ p + 2 ] + rb[ m + r * 4 + 3 ];

			} else {

				const u = ( - s - 1 ) * 3;
				pos[ p ] = un[ u ]; pos[ p + 1 ] = un[ u + 1 ]; pos[ p + 2 ] = un[ u + 2 ];

			}

		}

		for ( const i of this.vertices ) sum[ i * 3 ] = sum[ i * 3 + 1 ] = sum[ i * 3 + 2 ] = 0;
		accumulate( this._faces, this._touched, pos, sum );
		const v = this.vertices;
		for ( let k = 0; k < v.length; k ++ ) {

			const i = v[ k ] * 3;
			normalize( sum, i );
			out[ k * 4 ] = sum[ i ]; out[ k * 4 + 1 ] = sum[ i + 1 ]; out[ k * 4 + 2 ] = sum[ i + 2 ];

		}

		return out;

	}

	/** Every vertex's normal from `positions` (nodes×3), into `out` (nodes×3). Returns `out`. */
	cpuFrame( positions, out ) {

		return CrbNormals.vertexNormals( this._faces, positions, out, this._all );

	}

	/** Area-weighted vertex normals of `faces` (all, or the listed ones) at `positions`. */
	static vertexNormals( faces, positions, out, faceList ) {

		out.fill( 0 );
		accumulate( faces, faceList, positions, out );
		for ( let i = 0; i < out.length; i += 3 ) normalize( out, i );
		return out;

	}

}

export { CrbNormals };
