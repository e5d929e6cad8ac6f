//! Rigid transforms and grid positions exactly as the decoder evaluates them (SPEC §12).
//!
//! The encoder makes every keep-or-split decision with these same functions on the same
//! quantised values, so what it tests is bit for bit what a decoder reconstructs: the error
//! bound is checked on the real output, not on an approximation of it.

/// A rigid transform as applied at decode time: `x = M p + t`, binary32, `m` row-major.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Affine {
    /// Rotation matrix, row-major.
    pub m: [f32; 9],
    /// Translation.
    pub t: [f32; 3],
}

impl Affine {
    /// The identity transform.
    pub const IDENTITY: Affine = Affine { m: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], t: [0.0; 3] };

    /// `M p + t`, each row summed left to right in binary32 (SPEC §12.2), with no fused
    /// multiply-add, so native and WebAssembly builds give identical bits.
    #[inline(always)]
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let m = &self.m;
        [
            m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + self.t[0],
            m[3] * p[0] + m[4] * p[1] + m[5] * p[2] + self.t[1],
            m[6] * p[0] + m[7] * p[1] + m[8] * p[2] + self.t[2],
        ]
    }

    /// The 3×4 row-major matrix `[m0 m1 m2 t0 m3 m4 m5 t1 m6 m7 m8 t2]`, as a GPU wants it.
    pub fn to_rows(&self) -> [f32; 12] {
        let m = &self.m;
        [m[0], m[1], m[2], self.t[0], m[3], m[4], m[5], self.t[1], m[6], m[7], m[8], self.t[2]]
    }

    /// Inverse of [`Affine::to_rows`].
    pub fn from_rows(r: &[f32; 12]) -> Affine {
        Affine { m: [r[0], r[1], r[2], r[4], r[5], r[6], r[8], r[9], r[10]], t: [r[3], r[7], r[11]] }
    }
}

/// A default-profile transform on its integer grid (SPEC §11.2): quaternion `(w, x, y, z)` in
/// units of the rotation step, translation of the pivot in units of the translation step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct QuantTransform {
    /// Quaternion components (w, x, y, z), not necessarily normalised.
    pub rot: [i32; 4],
    /// Translation of the pivot.
    pub trans: [i32; 3],
}

impl QuantTransform {
    /// Number of integer components: quaternion w, x, y, z, then translation x, y, z.
    pub const COMPONENTS: usize = 7;

    /// The components in file order (SPEC §11.2): `(w, x, y, z, tx, ty, tz)`. Prediction,
    /// residuals and the seven transform models are all indexed by this order.
    pub fn components(&self) -> [i32; QuantTransform::COMPONENTS] {
        let (r, t) = (self.rot, self.trans);
        [r[0], r[1], r[2], r[3], t[0], t[1], t[2]]
    }

    /// Inverse of [`QuantTransform::components`].
    pub fn from_components(v: [i32; QuantTransform::COMPONENTS]) -> QuantTransform {
        QuantTransform { rot: [v[0], v[1], v[2], v[3]], trans: [v[4], v[5], v[6]] }
    }
}

/// The scene-wide constants that turn a [`QuantTransform`] into an [`Affine`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TransformGrid {
    /// Size of one quaternion-component unit.
    pub rotation_step: f64,
    /// Size of one translation unit, scene units.
    pub translation_step: f64,
    /// Point the rotations turn about, scene units.
    pub pivot: [f64; 3],
}

impl TransformGrid {
    /// The quantised identity: `w` as close to 1 as the grid allows.
    pub fn identity(&self) -> QuantTransform {
        QuantTransform { rot: [(1.0 / self.rotation_step).round() as i32, 0, 0, 0], trans: [0; 3] }
    }

    /// SPEC §12.1: normalise the quaternion in binary64, build `R`, set
    /// `t = pivot + d - R pivot`, round both to binary32. `None` for a zero quaternion.
    pub fn affine(&self, q: &QuantTransform) -> Option<Affine> {
        let s = self.rotation_step;
        let [w, x, y, z] = q.rot.map(|c| f64::from(c) * s);
        let n = (w * w + x * x + y * y + z * z).sqrt();
        if !n.is_finite() || n <= 0.0 {
            return None;
        }
        let r = rotation_matrix([w / n, x / n, y / n, z / n]);
        let d = q.trans.map(|c| f64::from(c) * self.translation_step);
        let p = self.pivot;
        let mut t = [0f32; 3];
        for row in 0..3 {
            let rp = r[row * 3] * p[0] + r[row * 3 + 1] * p[1] + r[row * 3 + 2] * p[2];
            t[row] = (p[row] + d[row] - rp) as f32;
        }
        Some(Affine { m: r.map(|v| v as f32), t })
    }
}

/// The row-major rotation matrix of the unit quaternion `(w, x, y, z)`, each entry computed as
/// SPEC §12.1 writes it.
pub fn rotation_matrix([w, x, y, z]: [f64; 4]) -> [f64; 9] {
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

/// A uniform grid of positions (SPEC §12.3): coordinate `q` means `origin + q * step`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PositionGrid {
    /// Grid origin, scene units.
    pub origin: [f64; 3],
    /// Grid spacing, scene units.
    pub step: f64,
}

impl PositionGrid {
    /// The binary32 position of grid point `q`, computed in binary64 and rounded once.
    #[inline(always)]
    pub fn position(&self, q: [i32; 3]) -> [f32; 3] {
        [
            (self.origin[0] + f64::from(q[0]) * self.step) as f32,
            (self.origin[1] + f64::from(q[1]) * self.step) as f32,
            (self.origin[2] + f64::from(q[2]) * self.step) as f32,
        ]
    }

    /// The grid point nearest to `x` (halves away from zero); `None` outside the i32 range.
    #[inline]
    pub fn nearest(&self, x: [f32; 3]) -> Option<[i32; 3]> {
        let mut q = [0i32; 3];
        for a in 0..3 {
            let v = ((f64::from(x[a]) - self.origin[a]) / self.step).round();
            if !(v >= f64::from(i32::MIN) && v <= f64::from(i32::MAX)) {
                return None;
            }
            q[a] = v as i32;
        }
        Some(q)
    }
}
