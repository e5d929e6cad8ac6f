//! End-to-end checks of the stages on small procedural scenes with known answers.

use glam::{Quat, Vec3};

use crate::procedural::{box_points, rigid_scene, RigidPart};
use crate::{encode, EncodeOptions, Profile, Scene};

/// The largest distance of any decoded node from the input, measured here from the decoded
/// frames (not by the encoder's own check). A NaN or infinite position fails.
fn decoded_max_error(bytes: &[u8], scene: &Scene) -> f64 {
    let file = crb_decoder::CrbFile::parse(bytes).unwrap();
    let mut frame = vec![0f32; scene.nodes * 3];
    let mut max = 0f64;
    for f in 0..scene.frames {
        file.frame_into(f as u32, &mut frame).unwrap();
        for (got, want) in frame.chunks_exact(3).zip(scene.frame(f).chunks_exact(3)) {
            let d = got.iter().zip(want).map(|(&g, &w)| (f64::from(g) - f64::from(w)).powi(2)).sum::<f64>().sqrt();
            assert!(d.is_finite(), "frame {f}: decoded {got:?} for {want:?}");
            max = max.max(d);
        }
    }
    max
}

fn three_boxes_moving_apart(frames: usize) -> crate::Scene {
    let dirs = [Vec3::X, Vec3::Y, -Vec3::X - Vec3::Z];
    let parts: Vec<RigidPart> = dirs
        .iter()
        .enumerate()
        .map(|(k, &d)| RigidPart {
            points: box_points(Vec3::splat(0.3), 6),
            pose: Box::new(move |f| {
                let t = f as f32 / 30.0;
                (Quat::from_axis_angle(d.normalize(), 0.7 * t * (k as f32 + 1.0)), d * (1.0 + 0.8 * t))
            }),
        })
        .collect();
    rigid_scene(&parts, frames)
}

#[test]
fn three_rigid_boxes_moving_apart_give_exactly_three_rigid_bodies() {
    let scene = three_boxes_moving_apart(40);
    for profile in [Profile::Default, Profile::Paper] {
        let out = encode(&scene, &EncodeOptions { eps: 0.002, profile, ..Default::default() }).unwrap();
        assert_eq!(out.report.rbs, 3, "{profile:?}: {:?}", out.report);
        assert_eq!(out.report.uns, 0, "{profile:?}");
        let measured = decoded_max_error(&out.bytes, &scene);
        assert!(measured <= 0.002, "{profile:?}: {measured}");
    }
}

/// Two boxes that move as one until frame `k`, then apart.
fn pair_splitting_at(k: usize, frames: usize) -> crate::Scene {
    let pose = move |side: f32| {
        Box::new(move |f: usize| {
            let t = f as f32 / 30.0;
            let apart = if f < k { 0.0 } else { (f - k + 1) as f32 * 0.05 };
            let r = Quat::from_rotation_y(0.5 * t);
            (r, r * Vec3::new(side * (0.6 + apart), 0.0, 0.0) + Vec3::new(0.0, 0.2 * t, 0.0))
        }) as Box<dyn Fn(usize) -> (Quat, Vec3)>
    };
    let parts = [RigidPart { points: box_points(Vec3::splat(0.25), 6), pose: pose(-1.0) }, RigidPart { points: box_points(Vec3::splat(0.25), 6), pose: pose(1.0) }];
    rigid_scene(&parts, frames)
}

#[test]
fn rigid_scene_that_splits_at_frame_k_gives_a_crb_tree_split_at_k() {
    let k = 17;
    let scene = pair_splitting_at(k, 40);
    let out = encode(&scene, &EncodeOptions { eps: 0.002, ..Default::default() }).unwrap();
    let file = crb_decoder::CrbFile::parse(&out.bytes).unwrap();
    let crbs = &file.tables().crbs;
    assert_eq!(crbs[0].parent, None);
    assert_eq!(crbs[0].te, k as u32 - 1, "{crbs:?}");
    let children: Vec<_> = crbs.iter().filter(|c| c.parent == Some(0)).collect();
    assert_eq!(children.len(), 2, "{crbs:?}");
    assert!(children.iter().all(|c| c.ts == k as u32 && c.te == 39));
    assert_eq!(crbs.len(), 3);
}

#[test]
fn node_that_follows_its_crb_until_frame_k_then_drifts_is_stored_from_k() {
    let k = 23;
    let box_scene = rigid_scene(&[RigidPart { points: box_points(Vec3::splat(0.3), 6), pose: Box::new(|f| (Quat::from_rotation_z(0.02 * f as f32), Vec3::new(0.01 * f as f32, 0.0, 0.0))) }], 50);
    // One more node, riding on the box (at its corner + 0.1) until k, then drifting away.
    let mut positions = Vec::new();
    for f in 0..50 {
        positions.extend_from_slice(box_scene.frame(f));
        let r = Quat::from_rotation_z(0.02 * f as f32);
        let mut p = r * Vec3::new(0.4, 0.3, 0.3) + Vec3::new(0.01 * f as f32, 0.0, 0.0);
        if f >= k {
            p += Vec3::new(0.0, 0.0, 0.03 * (f - k + 1) as f32);
        }
        positions.extend_from_slice(&p.to_array());
    }
    let scene = crate::Scene { frames: 50, nodes: box_scene.nodes + 1, positions: positions.into(), frame_rate: 30.0, ..Default::default() };
    let out = encode(&scene, &EncodeOptions { eps: 0.002, ..Default::default() }).unwrap();
    let file = crb_decoder::CrbFile::parse(&out.bytes).unwrap();
    let uns = &file.tables().uns;
    assert_eq!(uns.len(), 1, "{uns:?}");
    assert_eq!(uns[0].node, box_scene.nodes as u32);
    assert_eq!(uns[0].rigid_end, k as u32);
}

#[test]
fn free_particles_are_stored_within_the_bound_in_both_profiles() {
    let mut rng = crb_decoder::rng::SplitMix64::new(3);
    let (frames, nodes) = (30, 200);
    let mut positions = Vec::new();
    let seeds: Vec<[f32; 3]> = (0..nodes).map(|_| [rng.next_f32(), rng.next_f32(), rng.next_f32()]).collect();
    for f in 0..frames {
        for s in &seeds {
            positions.extend_from_slice(&[s[0] + rng.next_f32() * 0.1 * f as f32, s[1] - 0.01 * (f * f) as f32, s[2]]);
        }
    }
    let scene = crate::Scene { frames, nodes, positions: positions.into(), frame_rate: 30.0, ..Default::default() };
    for profile in [Profile::Default, Profile::Paper] {
        let out = encode(&scene, &EncodeOptions { eps: 0.01, profile, ..Default::default() }).unwrap();
        let measured = decoded_max_error(&out.bytes, &scene);
        assert!(measured <= 0.01, "{profile:?}: {measured}");
        // Free particles have no rigid partners: every node is stored.
        assert_eq!(out.report.uns, nodes, "{profile:?}");
    }
}

/// Nodes of frame 0 decoded farther than `d` from the input. Frame 0 shows the reference
/// positions (root CRBs hold the identity there).
fn frame0_moved_past(bytes: &[u8], scene: &Scene, d: f64) -> usize {
    let file = crb_decoder::CrbFile::parse(bytes).unwrap();
    let mut frame = vec![0f32; scene.nodes * 3];
    file.frame_into(0, &mut frame).unwrap();
    frame
        .chunks_exact(3)
        .zip(scene.frame(0).chunks_exact(3))
        .filter(|(got, want)| got.iter().zip(*want).map(|(&g, &w)| (f64::from(g) - f64::from(w)).powi(2)).sum::<f64>().sqrt() > d)
        .count()
}

#[test]
fn reference_positions_spend_the_rigid_fit_slack_only_where_node_gets_smaller() {
    let pose = || -> Box<dyn Fn(usize) -> (Quat, Vec3)> { Box::new(|f| (Quat::from_rotation_y(0.02 * f as f32), Vec3::new(0.01 * f as f32, 0.0, 0.0))) };
    // A lattice (points 6 cm apart in order) and a scatter of points in the same box.
    let lattice = rigid_scene(&[RigidPart { points: box_points(Vec3::splat(0.3), 11), pose: pose() }], 30);
    let mut rng = crb_decoder::rng::SplitMix64::new(7);
    let mut next = move || rng.next_f32() * 0.6 - 0.3;
    let scatter = rigid_scene(&[RigidPart { points: (0..500).map(|_| Vec3::new(next(), next(), next())).collect(), pose: pose() }], 30);
    for (scene, eps, placed) in [(&lattice, 0.05, false), (&scatter, 0.1, true)] {
        let n = scene.nodes;
        let out = encode(scene, &EncodeOptions { eps, ..Default::default() }).unwrap();
        assert_eq!((out.report.rbs, out.report.uns), (1, 0), "{:?}", out.report);
        assert!(decoded_max_error(&out.bytes, scene) <= eps);
        // Rounding to the node grid alone moves a node by at most ε/8.
        let moved = frame0_moved_past(&out.bytes, scene, eps / 8.0);
        if placed {
            // Scattered nodes: every grid step saved pays, and nodes move towards their
            // predecessors by up to what the rigid fit leaves of ε.
            assert!(moved > n / 2, "ε {eps}: {moved} of {n} nodes moved past rounding");
        } else {
            // On the lattice, deflate codes the regular spacing better than shorter but
            // irregular steps: the references stay rounded.
            assert_eq!(moved, 0, "ε {eps}");
        }
    }
}

#[test]
fn blocks_double_from_the_first_up_to_the_longest() {
    use crate::file_writer::block_layout;
    let lengths = |frames, first, longest| block_layout(frames, first, longest).iter().map(|b| b.len()).collect::<Vec<_>>();
    assert_eq!(lengths(40, 1, 16), [1, 2, 4, 8, 16, 9]);
    assert_eq!(lengths(20, 3, 4), [3, 4, 4, 4, 4, 1]);
    assert_eq!(lengths(5, 16, 16), [5]);
    assert_eq!(lengths(1, 1, 1), [1]);
    // Consecutive, from frame 0 to the last.
    let blocks = block_layout(81, 1, 16);
    assert_eq!((blocks[0].start, blocks[blocks.len() - 1].end), (0, 81));
    assert!(blocks.windows(2).all(|w| w[0].end == w[1].start));
}

#[test]
fn un_tracks_code_the_same_whatever_their_window() {
    // The stored UN tracks are made a window of blocks at a time, as many blocks as there are
    // threads: one thread makes a window per block, three a window per three blocks.
    let demo = crate::procedural::demo_scene();
    // The cloth, the demo's last nodes: UNs stored from frame 0 and from later rigid ends.
    let scene = demo.subset(0..40, &(demo.nodes - 600..demo.nodes).collect::<Vec<_>>());
    let opts = EncodeOptions { eps: 0.005, block_frames: 4, backend: crate::BackendChoice::Cpu, ..Default::default() };
    let in_pool = |threads| rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| encode(&scene, &opts).unwrap());
    let (one, three) = (in_pool(1), in_pool(3));
    assert!(one.report.uns > 100, "{:?}", one.report);
    assert_eq!(one.bytes, three.bytes);
    assert!(decoded_max_error(&one.bytes, &scene) <= 0.005);
}

/// Compact motions and heap pages handed back change no byte: a cut of fem_bunny (hundreds of
/// small bodies, most of them dissolved, and UNs that follow the tree) encodes the same with
/// low memory on and off (kept as rigid bodies, which low memory is about, although every
/// node unassigned codes this cut smaller).
#[test]
fn low_memory_writes_the_same_file() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/datasets/fem_bunny/positions.npy");
    let scene = crate::input::load(&root, &crate::input::InputOptions::default()).unwrap();
    let nodes: Vec<usize> = (0..scene.nodes).step_by(2).collect();
    let cut = scene.subset(200..320, &nodes);
    let encode_with = |low_memory| encode(&cut, &EncodeOptions { low_memory: Some(low_memory), backend: crate::BackendChoice::Cpu, decomposition: crate::Decomposition::RigidBodies, ..Default::default() }).unwrap();
    let (on, off) = (encode_with(true), encode_with(false));
    assert!(on.report.rbs >= 3 && on.report.uns > 1000 && on.report.srbs > 10 * on.report.rbs, "{:?}", (on.report.rbs, on.report.uns, on.report.srbs));
    assert!(on.bytes == off.bytes, "{} bytes against {}", on.bytes.len(), off.bytes.len());
}

/// The UN grid step follows the motion: particles moving smoothly against ε are stored on a
/// grid finer than rounding needs (snapping then lands on the prediction more often), and
/// particles jumping several ε a frame on the coarsest. Either way every node keeps the bound.
#[test]
fn the_un_grid_is_finer_where_motion_is_smooth_against_eps() {
    let mut rng = crb_decoder::rng::SplitMix64::new(11);
    let (frames, nodes, eps) = (40, 400, 0.01);
    let seeds: Vec<[f32; 3]> = (0..nodes).map(|_| [rng.next_f32(), rng.next_f32(), rng.next_f32()]).collect();
    let scene_of = |at: &mut dyn FnMut(usize, &[f32; 3]) -> [f32; 3]| {
        let positions: Vec<f32> = (0..frames).flat_map(|f| seeds.iter().flat_map(|s| at(f, s)).collect::<Vec<_>>()).collect();
        crate::Scene { frames, nodes, positions: positions.into(), frame_rate: 30.0, ..Default::default() }
    };
    // A swirl of neighbouring phases: 2 cm a frame, turning by 4 mm a frame², under ε.
    let smooth = scene_of(&mut |f, s| {
        let a = 0.2 * f as f32 + 100.0 * (s[0] + s[1] + s[2]);
        [s[0] + 0.1 * a.cos(), s[1] + 0.1 * a.sin(), s[2]]
    });
    // Jumps of up to 5 ε a frame on every axis.
    let jumping = scene_of(&mut |_, s| [s[0] + rng.next_f32() * 0.05, s[1] + rng.next_f32() * 0.05, s[2] + rng.next_f32() * 0.05]);
    let largest = 2.0 * eps / 3f64.sqrt();
    for (scene, finer) in [(&smooth, true), (&jumping, false)] {
        let out = encode(scene, &EncodeOptions { eps, ..Default::default() }).unwrap();
        assert!(out.report.uns > nodes / 2, "{:?}", out.report);
        assert!(decoded_max_error(&out.bytes, scene) <= eps);
        let step = crb_decoder::CrbFile::parse(&out.bytes).unwrap().header().un_grid.step;
        assert!(step <= largest * 1.000_001, "{step} against {largest}");
        assert_eq!(step < largest * 0.95, finer, "smooth {finer}: step {step}, largest {largest}");
    }
}

/// A sheet of `side × side` nodes under a travelling wave: locally near-rigid for a few frames,
/// so the encoder finds many small, short-lived bodies.
fn waving_sheet(side: usize, frames: usize) -> Scene {
    let mut positions = Vec::with_capacity(frames * side * side * 3);
    for f in 0..frames {
        for i in 0..side * side {
            let (x, y) = ((i % side) as f32 * 0.02, (i / side) as f32 * 0.02);
            positions.extend_from_slice(&[x, y, 0.05 * (6.0 * x - 0.25 * f as f32).sin() * (1.0 + y)]);
        }
    }
    Scene { frames, nodes: side * side, positions: positions.into(), frame_rate: 30.0, ..Default::default() }
}

#[test]
fn the_default_decomposition_is_the_smaller_file_of_the_rigid_bodies_and_of_none() {
    use crate::{Decomposition, UnassignedCost};
    // 900 nodes: the alternative is coded in full; 3600: estimated from a sample first.
    for (name, scene, eps) in [("boxes", three_boxes_moving_apart(40), 0.002), ("sheet", waving_sheet(30, 24), 0.004), ("big sheet", waving_sheet(60, 24), 0.004)] {
        let with = |decomposition| encode(&scene, &EncodeOptions { eps, decomposition, ..Default::default() }).unwrap();
        let (chosen, rigid, none) = (with(Decomposition::Smallest), with(Decomposition::RigidBodies), with(Decomposition::Unassigned));
        assert_eq!(none.report.rbs, 0, "{name}");
        assert_eq!(none.report.uns, scene.nodes, "{name}");
        assert!(rigid.report.rbs > 0, "{name}: {:?}", rigid.report);
        assert!(decoded_max_error(&none.bytes, &scene) <= eps, "{name}");
        assert!(chosen.bytes.len() <= rigid.bytes.len(), "{name}: {} > {}", chosen.bytes.len(), rigid.bytes.len());
        assert_eq!(chosen.report.decomposition == Decomposition::Unassigned, chosen.report.rbs == 0, "{name}");
        match chosen.report.unassigned_bytes {
            Some(UnassignedCost::Exact(bytes)) => {
                assert_eq!(bytes, none.bytes.len(), "{name}");
                assert_eq!(chosen.bytes.len(), rigid.bytes.len().min(none.bytes.len()), "{name}");
            }
            Some(UnassignedCost::Estimated(_)) => assert!(scene.nodes > 1024, "{name}: a small scene is costed exactly"),
            None => panic!("{name}: the alternative was not costed"),
        }
        if name == "boxes" {
            assert_eq!(chosen.bytes, rigid.bytes, "three rigid boxes code smaller as rigid bodies");
        }
    }
}
