//! Least-squares rigid fit (Horn's closed form, the quaternion twin of Kabsch) and the stored
//! rigid transform of RBD+ITS as its decoder evaluates it.
//!
//! In: two point sets in correspondence. Out: the rotation (unit quaternion `w, x, y, z`) and
//! the centroids such that `dst ≈ R (src − c_src) + c_dst` in the least-squares sense.
//!
//! This is the bench's own copy for the RBD+ITS baseline; it does not depend on the encoder
//! crate's internals, so the baseline stays what the paper describes whatever crb does.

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

/// Eigenvector of the largest eigenvalue of a symmetric 4×4 matrix (cyclic Jacobi).
fn top_eigenvector(mut a: [[f64; 4]; 4]) -> [f64; 4] {
    let mut v = [[0f64; 4]; 4];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _sweep in 0..32 {
        let off: f64 = (0..4).flat_map(|i| (0..4).filter(move |&j| j != i).map(move |j| (i, j))).map(|(i, j)| a[i][j] * a[i][j]).sum();
        let scale: f64 = (0..4).map(|i| a[i][i] * a[i][i]).sum::<f64>() + off;
        if off <= 1e-30 * scale.max(1e-300) {
            break;
        }
        for p in 0..3 {
            for q in p + 1..4 {
                if a[p][q].abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..4 {
                    let (akp, akq) = (a[k][p], a[k][q]);
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..4 {
                    let (apk, aqk) = (a[p][k], a[q][k]);
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for row in v.iter_mut() {
                    let (vp, vq) = (row[p], row[q]);
                    row[p] = c * vp - s * vq;
                    row[q] = s * vp + c * vq;
                }
            }
        }
    }
    let best = (0..4).max_by(|&i, &j| a[i][i].total_cmp(&a[j][j])).unwrap();
    [v[0][best], v[1][best], v[2][best], v[3][best]]
}

/// Least-squares rotation taking `src` to `dst` (both of the same length ≥ 1):
/// `(q, c_src, c_dst)` with `dst ≈ R(q)(src − c_src) + c_dst`. `q` is `(w, x, y, z)`, unit,
/// with `w ≥ 0`.
pub fn fit(src: &[[f64; 3]], dst: &[[f64; 3]]) -> ([f64; 4], [f64; 3], [f64; 3]) {
    assert_eq!(src.len(), dst.len());
    let (cs, cd) = (centroid(src), centroid(dst));
    let mut s = [[0f64; 3]; 3];
    for (p, q) in src.iter().zip(dst) {
        let a = [p[0] - cs[0], p[1] - cs[1], p[2] - cs[2]];
        let b = [q[0] - cd[0], q[1] - cd[1], q[2] - cd[2]];
        for i in 0..3 {
            for j in 0..3 {
                s[i][j] += a[i] * b[j];
            }
        }
    }
    let [[sxx, sxy, sxz], [syx, syy, syz], [szx, szy, szz]] = s;
    let n = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let mut q = top_eigenvector(n);
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !(norm > 0.0) {
        q = [1.0, 0.0, 0.0, 0.0];
    } else {
        let sign = if q[0] < 0.0 { -1.0 } else { 1.0 };
        q = q.map(|v| sign * v / norm);
    }
    (q, cs, cd)
}

/// Rotation matrix (row-major) of quaternion `(w, x, y, z)`, normalised in f64 first.
pub fn matrix(q: [f64; 4]) -> [f64; 9] {
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let [w, x, y, z] = if n > 0.0 { q.map(|v| v / n) } else { [1.0, 0.0, 0.0, 0.0] };
    [
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    ]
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
    fn fit_recovers_a_rotation() {
        let src = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.3, 0.1, 1.5]];
        let q = {
            let (h, ax) = (0.7f64 / 2.0, [0.2f64, -0.5, 0.84]);
            let n = ax.iter().map(|v| v * v).sum::<f64>().sqrt();
            [h.cos(), h.sin() * ax[0] / n, h.sin() * ax[1] / n, h.sin() * ax[2] / n]
        };
        let m = matrix(q);
        let dst: Vec<[f64; 3]> = src
            .iter()
            .map(|p| [0, 1, 2].map(|r| m[r * 3] * p[0] + m[r * 3 + 1] * p[1] + m[r * 3 + 2] * p[2] + [5.0, -1.0, 2.0][r]))
            .collect();
        let (fq, cs, cd) = fit(&src, &dst);
        let fm = matrix(fq);
        for (p, d) in src.iter().zip(&dst) {
            for r in 0..3 {
                let x = fm[r * 3] * (p[0] - cs[0]) + fm[r * 3 + 1] * (p[1] - cs[1]) + fm[r * 3 + 2] * (p[2] - cs[2]) + cd[r];
                assert!((x - d[r]).abs() < 1e-9, "{x} vs {}", d[r]);
            }
        }
    }
}
