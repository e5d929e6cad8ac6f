//! Procedural scenes: the demo (rigid parts, a deforming part and free particles) and the
//! small scenes the stage tests are built from. They are the project's own, so the demo and
//! the tests need no outside data.

use crb_decoder::rng::SplitMix64;
use glam::{Quat, Vec3};

use crate::scene::Scene;

/// Points on the surface of an axis-aligned box of half-size `half` centred at the origin,
/// `per_edge`² per face.
pub fn box_points(half: Vec3, per_edge: usize) -> Vec<Vec3> {
    let mut pts = Vec::new();
    let n = per_edge.max(2);
    for axis in 0..3 {
        for side in [-1.0f32, 1.0] {
            for a in 0..n {
                for b in 0..n {
                    let u = a as f32 / (n - 1) as f32 * 2.0 - 1.0;
                    let v = b as f32 / (n - 1) as f32 * 2.0 - 1.0;
                    let mut p = [0f32; 3];
                    p[axis] = side;
                    p[(axis + 1) % 3] = u;
                    p[(axis + 2) % 3] = v;
                    pts.push(Vec3::from_array(p) * half);
                }
            }
        }
    }
    pts
}

/// Triangles over [`box_points`]`(_, per_edge)` numbered from `first`: each face's grid of
/// points as two triangles a cell, wound outwards on the positive sides.
pub fn box_faces(per_edge: usize, first: u32) -> Vec<[u32; 3]> {
    let n = per_edge.max(2) as u32;
    let mut faces = Vec::new();
    for face in 0..6 {
        let base = first + face * n * n;
        for a in 0..n - 1 {
            for b in 0..n - 1 {
                let v = base + a * n + b;
                faces.extend([[v, v + n, v + 1], [v + 1, v + n, v + n + 1]]);
            }
        }
    }
    faces
}

/// A rigid body in a procedural scene: its local points and its pose at each frame.
pub struct RigidPart {
    /// Points in body coordinates.
    pub points: Vec<Vec3>,
    /// Pose (rotation, translation) per frame.
    pub pose: Box<dyn Fn(usize) -> (Quat, Vec3)>,
}

/// A scene made of rigid parts, frame-major.
pub fn rigid_scene(parts: &[RigidPart], frames: usize) -> Scene {
    let nodes: usize = parts.iter().map(|p| p.points.len()).sum();
    let mut positions = Vec::with_capacity(frames * nodes * 3);
    for f in 0..frames {
        for part in parts {
            let (r, t) = (part.pose)(f);
            for &p in &part.points {
                positions.extend_from_slice(&(r * p + t).to_array());
            }
        }
    }
    Scene { frames, nodes, positions: positions.into(), frame_rate: 30.0, ..Scene::default() }
}

/// The demo scene: two spinning boxes that drift apart, a waving sheet (deforming), and a
/// fountain of free particles. About 6,000 nodes over 120 frames.
pub fn demo_scene() -> Scene {
    let frames = 120;
    let a = box_points(Vec3::new(0.6, 0.4, 0.3), 14);
    let b = box_points(Vec3::new(0.35, 0.35, 0.35), 12);
    let parts = [
        RigidPart {
            points: a,
            pose: Box::new(|f| {
                let t = f as f32 / 30.0;
                (Quat::from_rotation_y(0.8 * t) * Quat::from_rotation_x(0.3 * t), Vec3::new(-1.5 - 0.3 * t, 1.0, 0.0))
            }),
        },
        RigidPart {
            points: b,
            pose: Box::new(|f| {
                let t = f as f32 / 30.0;
                (Quat::from_rotation_z(-1.1 * t), Vec3::new(1.5 + 0.3 * t, 1.0 + 0.2 * (2.0 * t).sin(), 0.0))
            }),
        },
    ];
    let rigid = rigid_scene(&parts, frames);
    // A 40 × 40 sheet with a travelling wave.
    let sheet = 40;
    let mut rng = SplitMix64::new(7);
    let particles = 800;
    let seeds: Vec<(Vec3, Vec3)> = (0..particles)
        .map(|_| {
            let p = Vec3::new(rng.next_f32() * 0.4 - 0.2, 0.0, rng.next_f32() * 0.4 - 0.2 - 2.0);
            let v = Vec3::new(rng.next_f32() * 1.2 - 0.6, 3.0 + rng.next_f32() * 1.5, rng.next_f32() * 1.2 - 0.6);
            (p, v)
        })
        .collect();
    let nodes = rigid.nodes + sheet * sheet + particles;
    let mut positions = Vec::with_capacity(frames * nodes * 3);
    let mut faces = Vec::new();
    let base = rigid.nodes as u32;
    for y in 0..sheet - 1 {
        for x in 0..sheet - 1 {
            let i = base + (y * sheet + x) as u32;
            faces.push([i, i + 1, i + sheet as u32]);
            faces.push([i + 1, i + sheet as u32 + 1, i + sheet as u32]);
        }
    }
    for f in 0..frames {
        positions.extend_from_slice(rigid.frame(f));
        let t = f as f32 / 30.0;
        for y in 0..sheet {
            for x in 0..sheet {
                let (u, v) = (x as f32 / (sheet - 1) as f32, y as f32 / (sheet - 1) as f32);
                let h = 0.25 * (6.0 * u - 3.0 * t).sin() * v;
                positions.extend_from_slice(&[u * 2.0 - 1.0, -0.5 + h, v * 2.0 + 0.5]);
            }
        }
        for &(p, v) in &seeds {
            // Each particle is launched at its own time and falls under gravity, looping.
            let age = (t + p.x.abs() * 5.0) % 1.2;
            let q = p + v * age + Vec3::new(0.0, -4.9 * age * age, 0.0);
            positions.extend_from_slice(&q.to_array());
        }
    }
    let mut colors = vec![[200u8, 80, 60]; nodes];
    colors[parts[0].points.len()..rigid.nodes].fill([60, 120, 200]);
    colors[rigid.nodes..rigid.nodes + sheet * sheet].fill([90, 180, 90]);
    colors[rigid.nodes + sheet * sheet..].fill([230, 230, 240]);
    Scene { frames, nodes, positions: positions.into(), faces: Some(faces), colors: Some(colors), frame_rate: 30.0, ..Scene::default() }
}
