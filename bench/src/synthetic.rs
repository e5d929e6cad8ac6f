//! Small synthetic scenes for tests: rigid motion, noise and a node that drifts.
//!
//! Deterministic (the seeded [`SplitMix64`]), so a failing test fails every time.

use crb_decoder::rng::SplitMix64;
use crb_encoder::scene::Scene;

/// Uniform in `[-a, a)`.
fn sym(rng: &mut SplitMix64, a: f64) -> f64 {
    (rng.next_f64() * 2.0 - 1.0) * a
}

fn rot(axis: [f64; 3], angle: f64, p: [f64; 3]) -> [f64; 3] {
    let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    let k = axis.map(|v| v / n);
    let (s, c) = angle.sin_cos();
    let kxp = [k[1] * p[2] - k[2] * p[1], k[2] * p[0] - k[0] * p[2], k[0] * p[1] - k[1] * p[0]];
    let kp = k[0] * p[0] + k[1] * p[1] + k[2] * p[2];
    [0, 1, 2].map(|a| p[a] * c + kxp[a] * s + k[a] * kp * (1.0 - c))
}

/// Which kinds of motion a synthetic scene holds.
#[derive(Clone, Copy, Debug)]
pub struct Recipe {
    /// Number of frames.
    pub frames: usize,
    /// Nodes per rigid body (two bodies: one spinning and falling, one sliding).
    pub per_body: usize,
    /// Free particles with random-walk trajectories.
    pub particles: usize,
    /// Amplitude of per-node, per-frame noise, metres.
    pub noise: f64,
    /// Add one node of the first body that drifts away from it (metres per frame).
    pub drift: f64,
}

impl Default for Recipe {
    fn default() -> Self {
        Recipe { frames: 24, per_body: 60, particles: 30, noise: 0.001, drift: 0.02 }
    }
}

/// A scene in metres, about 2 m across: two rigid bodies, noisy, one drifting node, particles.
pub fn scene(r: Recipe, seed: u64) -> Scene {
    let mut rng = SplitMix64::new(seed);
    let body = |rng: &mut SplitMix64| -> Vec<[f64; 3]> { (0..r.per_body).map(|_| [sym(rng, 0.5), sym(rng, 0.3), sym(rng, 0.4)]).collect() };
    let (b1, b2) = (body(&mut rng), body(&mut rng));
    let mut walk: Vec<[f64; 3]> = (0..r.particles).map(|_| [sym(&mut rng, 1.0), sym(&mut rng, 1.0), sym(&mut rng, 1.0)]).collect();
    let nodes = 2 * r.per_body + r.particles + usize::from(r.drift != 0.0);
    let mut positions = Vec::with_capacity(r.frames * nodes * 3);
    for f in 0..r.frames {
        let t = f as f64 / 30.0;
        let mut frame: Vec<[f64; 3]> = Vec::with_capacity(nodes);
        for p in &b1 {
            let q = rot([0.3, 1.0, 0.2], 2.0 * t, *p);
            frame.push([q[0] + 0.5, q[1] + 1.0 - 2.0 * t * t, q[2]]);
        }
        for p in &b2 {
            let q = rot([0.0, 0.0, 1.0], 0.4 * t, *p);
            frame.push([q[0] - 1.0 + 0.8 * t, q[1], q[2] + 0.5]);
        }
        for w in walk.iter_mut() {
            for c in w.iter_mut() {
                *c += sym(&mut rng, 0.02);
            }
            frame.push(*w);
        }
        if r.drift != 0.0 {
            let q = rot([0.3, 1.0, 0.2], 2.0 * t, b1[0]);
            frame.push([q[0] + 0.5 + r.drift * f as f64, q[1] + 1.0 - 2.0 * t * t, q[2]]);
        }
        for p in frame {
            for c in p {
                positions.push((c + sym(&mut rng, r.noise)) as f32);
            }
        }
    }
    Scene { frames: r.frames, nodes, positions: positions.into(), frame_rate: 30.0, ..Default::default() }
}
