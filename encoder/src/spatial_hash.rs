//! A uniform hash grid over frame-0 positions, for the radius-limited searches of the UN
//! compressions.

use foldhash::HashMap;

/// Points bucketed by a cubic cell of side `cell`.
pub struct SpatialHash {
    cell: f32,
    buckets: HashMap<[i32; 3], Vec<u32>>,
}

impl SpatialHash {
    /// Buckets `ids`, whose positions are `points[id]`.
    pub fn new(points: &[[f32; 3]], ids: impl IntoIterator<Item = u32>, cell: f32) -> SpatialHash {
        let mut hash = SpatialHash { cell: cell.max(f32::MIN_POSITIVE), buckets: HashMap::default() };
        for id in ids {
            let key = hash.key(points[id as usize]);
            hash.buckets.entry(key).or_default().push(id);
        }
        hash
    }

    fn key(&self, p: [f32; 3]) -> [i32; 3] {
        p.map(|v| (v / self.cell).floor() as i32)
    }

    /// Up to `limit` ids within one cell of `p` on each axis (a superset of those within
    /// `cell`), nearest first.
    pub fn near(&self, points: &[[f32; 3]], p: [f32; 3], limit: usize) -> Vec<u32> {
        // One integer key per candidate, distance then id: squared distances are never
        // negative, so their bits order as the numbers do, and integer keys sort several times
        // faster than a comparison closure.
        let key = |id: u32| {
            let q = points[id as usize];
            let d2 = (0..3).map(|a| (q[a] - p[a]).powi(2)).sum::<f32>();
            u64::from(d2.to_bits()) << 32 | u64::from(id)
        };
        let k = self.key(p);
        let mut keyed: Vec<u64> = Vec::new();
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(ids) = self.buckets.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) {
                        keyed.extend(ids.iter().map(|&id| key(id)));
                    }
                }
            }
        }
        if keyed.len() > limit && limit > 0 {
            keyed.select_nth_unstable(limit - 1);
            keyed.truncate(limit);
        }
        keyed.sort_unstable();
        keyed.into_iter().map(|k| k as u32).collect()
    }
}
