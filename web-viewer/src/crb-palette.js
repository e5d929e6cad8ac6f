/**
 * crb-palette.js: the colours of the viewer's colour modes, computed once on the CPU so that
 * the GPU path (per-RB colour texture) and the CPU fallback (per-node colour attribute) show
 * exactly the same RGB8 values.
 *
 * Modes:
 *   'original' the file's per-node colours (or a height gradient / flat tone without them)
 *   'rb'       a distinct colour per rigid body; unassigned nodes grey
 *   'crb'      a distinct colour per CRB live at the current frame (the paper's Figures 1, 9)
 *   'un'       unassigned nodes red, rigidly moving nodes blue-grey
 */
class CrbPalette {

	/** The colour modes, in UI order. */
	static get modes() {

		return [ 'original', 'rb', 'crb', 'un' ];

	}

	/** Colour of unassigned nodes in 'rb'/'crb' mode and in 'un' mode, RGB8. */
	static unColor( mode ) {

		return mode === 'un' ? [ 230, 60, 50 ] : [ 150, 150, 150 ];

	}

	/** Colour of rigid nodes in 'un' mode, RGB8. */
	static get rigidColor() {

		return [ 90, 130, 200 ];

	}

	/**
	 * Colour `i` of a sequence of distinct colours (golden-angle hue walk with varying
	 * lightness), written as RGB8 into `out` at `offset`.
	 */
	static indexColor( i, out, offset ) {

		const h = ( i * 0.618033988749895 ) % 1;
		const s = 0.65 + 0.25 * ( ( i >> 1 ) % 2 );
		const l = 0.45 + 0.15 * ( i % 3 ) / 2;
		// HSL → RGB.
		const a = s * Math.min( l, 1 - l );
		for ( let k = 0; k < 3; k ++ ) {

			const n = [ 0, 8, 4 ][ k ];
			const m = ( n + h * 12 ) % 12;
			const c = l - a * Math.max( - 1, Math.min( m - 3, 9 - m, 1 ) );
			out[ offset + k ] = Math.round( c * 255 );

		}

	}

	/**
	 * Fills `out` (Uint8Array, 4 bytes per RB: RGBA8 texels) with each RB's colour in `mode`.
	 * `rbCrb` (live CRB per RB) is needed for 'crb'.
	 */
	static fillRbColors( mode, rbCount, rbCrb, out ) {

		if ( mode === 'un' ) {

			const [ r, g, b ] = CrbPalette.rigidColor;
			for ( let i = 0; i < rbCount; i ++ ) {

				out[ i * 4 ] = r; out[ i * 4 + 1 ] = g; out[ i * 4 + 2 ] = b; out[ i * 4 + 3 ] = 255;

			}

			return out;

		}

		for ( let i = 0; i < rbCount; i ++ ) {

			CrbPalette.indexColor( mode === 'crb' && rbCrb ? rbCrb[ i ] : i, out, i * 4 );
			out[ i * 4 + 3 ] = 255;

		}

		return out;

	}

	/**
	 * The 'original' per-node colours, RGB8: the file's colours when it has them, else a
	 * gradient over the reference height for point scenes and a flat tone for meshes.
	 */
	static originalColors( nodes, fileColors, reference, isMesh ) {

		if ( fileColors ) return fileColors;
		const out = new Uint8Array( nodes * 3 );
		if ( isMesh ) {

			out.fill( 200 );
			for ( let i = 0; i < nodes; i ++ ) out[ i * 3 + 2 ] = 215;
			return out;

		}

		let lo = Infinity, hi = - Infinity;
		for ( let i = 0; i < nodes; i ++ ) {

			const y = reference[ i * 3 + 1 ];
			if ( y < lo ) lo = y;
			if ( y > hi ) hi = y;

		}

		const span = hi > lo ? hi - lo : 1;
		for ( let i = 0; i < nodes; i ++ ) {

			const t = ( reference[ i * 3 + 1 ] - lo ) / span;
			out[ i * 3 ] = Math.round( 40 + 200 * t );
			out[ i * 3 + 1 ] = Math.round( 120 + 60 * ( 1 - Math.abs( 2 * t - 1 ) ) );
			out[ i * 3 + 2 ] = Math.round( 230 - 180 * t );

		}

		return out;

	}

}

export { CrbPalette };
