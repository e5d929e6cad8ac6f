//! The stored rigid transform of RBD+ITS as its decoder evaluates it: a float32 unit
//! quaternion and translation about a float32 reference point. The fit itself is the
//! encoder's ([`crb_encoder::rigid_fit`]); this module only fixes how the baseline stores and
//! applies the result, so that encoder check and decoder agree bit for bit.

/// Centroid of `pts` (the origin for an empty slice).
pub fn centroid(pts: &[[f64; 3]]) -> [f64; 3] {
    let mut c = [0f64; 3];
    for p in pts {
        for a in 0..3 {
            c[a] += p[a];
        }
    }
    let n = pts.len().max(1) as f64;
    c.map(|v| v / n)
}

/// Rotation matrix (row-major) of quaternion `(w, x, y, z)`, normalised in f64 first.
pub fn matrix(q: [f64; 4]) -> [f64; 9] {
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    crb_decoder::transform::rotation_matrix(if n > 0.0 { q.map(|v| v / n) } else { [1.0, 0.0, 0.0, 0.0] })
}

/// A stored rigid transform `x = R(q)(p − c0) + t`, float32 as written to the stream, with the
/// matrix precomputed in f64. Encoder and decoder both evaluate [`Stored::apply`], so the error
/// the encoder checks is the error the decoder produces.
#[derive(Clone, Copy, Debug)]
pub struct Stored {
    /// Rotation matrix from the stored quaternion.
    pub m: [f64; 9],
    /// Body's reference point at frame 0 (stored once per body).
    pub c0: [f32; 3],
    /// Translation (where `c0` goes).
    pub t: [f32; 3],
}

impl Stored {
    /// From the stored float32 values.
    pub fn new(q: [f32; 4], c0: [f32; 3], t: [f32; 3]) -> Stored {
        Stored { m: matrix(q.map(f64::from)), c0, t }
    }
    /// `R (p − c0) + t` in f64, rounded once to float32.
    #[inline(always)]
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let d = [0, 1, 2].map(|a| f64::from(p[a]) - f64::from(self.c0[a]));
        let m = &self.m;
        [0, 1, 2].map(|r| (m[r * 3] * d[0] + m[r * 3 + 1] * d[1] + m[r * 3 + 2] * d[2] + f64::from(self.t[r])) as f32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stored_transform_turns_about_its_reference_point() {
        // 90° about z: (w, z) = (cos 45°, sin 45°).
        let h = std::f32::consts::FRAC_1_SQRT_2;
        let s = Stored::new([h, 0.0, 0.0, h], [1.0, 0.0, 0.0], [1.0, 0.0, 5.0]);
        let p = s.apply([2.0, 0.0, 0.0]);
        assert!((p[0] - 1.0).abs() < 1e-6 && (p[1] - 1.0).abs() < 1e-6 && (p[2] - 5.0).abs() < 1e-6, "{p:?}");
        assert_eq!(s.apply([1.0, 0.0, 0.0]), [1.0, 0.0, 5.0]);
    }
}
