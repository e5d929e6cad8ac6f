//! Every method on small synthetic scenes: the bound holds on the decoded output, decoding is
//! deterministic, and damaged streams are errors, never panics.

use super::*;
use crate::measure::measure;
use crate::synthetic::{scene, Recipe};

fn methods() -> Vec<Box<dyn Method>> {
    all()
}

fn check(m: &dyn Method, s: &Scene, eps: f64) -> (Encoded, Vec<f32>) {
    let enc = m.encode(s, eps, &Budget::unlimited()).unwrap_or_else(|e| panic!("{}: {e}", m.name()));
    let dec = m.decode(&enc.bytes, Shape::of(s)).unwrap_or_else(|e| panic!("{}: {e}", m.name()));
    assert_eq!(dec.len(), s.positions.len());
    let st = measure(s, &dec, eps);
    if m.lossless() {
        assert_eq!(st.inexact, 0, "{} is not lossless", m.name());
    } else {
        assert!(st.stats.max_error <= eps, "{} at ε={eps}: max error {}", m.name(), st.stats.max_error);
    }
    // Decoding is a function of the bytes alone.
    assert_eq!(m.decode(&enc.bytes, Shape::of(s)).unwrap(), dec);
    (enc, dec)
}

#[test]
fn every_method_keeps_the_bound_on_rigid_noisy_drifting_scenes() {
    for (seed, recipe) in [
        (1, Recipe::default()),
        (2, Recipe { noise: 0.0, drift: 0.0, particles: 0, ..Recipe::default() }),
        (3, Recipe { noise: 0.004, drift: 0.05, frames: 7, ..Recipe::default() }),
        (4, Recipe { frames: 1, ..Recipe::default() }),
        (5, Recipe { frames: 2, per_body: 3, particles: 1, ..Recipe::default() }),
    ] {
        let s = scene(recipe, seed);
        for eps in [0.002, 0.01, 0.05, 0.1] {
            for m in methods() {
                check(m.as_ref(), &s, eps);
            }
        }
    }
}

#[test]
fn damaged_streams_are_errors_not_panics() {
    let s = scene(Recipe { frames: 6, per_body: 8, particles: 4, ..Recipe::default() }, 9);
    for m in methods() {
        let enc = m.encode(&s, 0.01, &Budget::unlimited()).unwrap();
        let shape = Shape::of(&s);
        for cut in (0..enc.bytes.len()).step_by(1 + enc.bytes.len() / 200) {
            assert!(m.decode(&enc.bytes[..cut], shape).is_err(), "{}: prefix {cut} decoded", m.name());
        }
        let mut long = enc.bytes.clone();
        long.push(0);
        assert!(m.decode(&long, shape).is_err(), "{}: trailing byte accepted", m.name());
        let other = Shape { frames: s.frames + 1, nodes: s.nodes };
        assert!(m.decode(&enc.bytes, other).is_err(), "{}: wrong shape accepted", m.name());
        // Flipped bytes may decode to garbage, but must not panic.
        for k in (0..enc.bytes.len()).step_by(1 + enc.bytes.len() / 50) {
            let mut bad = enc.bytes.clone();
            bad[k] ^= 0x5a;
            let _ = m.decode(&bad, shape);
        }
    }
}

#[test]
fn rbd_finds_the_rigid_bodies_and_leaves_the_particles() {
    let r = Recipe { noise: 0.0005, drift: 0.05, ..Recipe::default() };
    let s = scene(r, 11);
    let (enc, _) = check(&rbd_its::RbdIts, &s, 0.01);
    let rbs = enc.info.rbs.unwrap();
    assert!((2..=4).contains(&rbs), "{rbs} bodies for 2 rigid parts");
    // The particles and the drifting node are left to ITS; nearly every body node is in a body.
    let uns = enc.info.uns.unwrap();
    assert!(uns > r.particles && uns <= r.particles + 1 + 8, "{uns} left over");
    // Rigid bodies beat per-node trajectories on rigid data.
    let its = its::Its.encode(&s, 0.01, &Budget::unlimited()).unwrap();
    assert!(enc.bytes.len() < its.bytes.len());
}

#[test]
fn rbd_reports_a_time_out() {
    let s = scene(Recipe::default(), 12);
    let e = rbd_its::RbdIts.encode(&s, 0.01, &Budget::seconds(0.0)).unwrap_err();
    let t = e.downcast_ref::<TimedOut>().expect("a TimedOut error");
    assert_eq!(t.limit_s, 0.0);
}

#[test]
fn its_keeps_two_keys_for_linear_motion() {
    let frames = 30;
    let positions: Vec<f32> = (0..frames).flat_map(|f| [f as f32 * 0.1, 1.0, -2.0 + f as f32 * 0.05]).collect();
    let s = Scene { frames, nodes: 1, positions: positions.into(), frame_rate: 30.0, ..Default::default() };
    let (enc, _) = check(&its::Its, &s, 0.001);
    assert_eq!(enc.info.its_keys, Some(2));
}

#[test]
fn tc_clusters_nodes_sharing_a_trajectory() {
    // Four nodes a millimetre apart moving together, one far away.
    let frames = 10;
    let mut positions = Vec::new();
    for f in 0..frames {
        let y = (f as f32 * 0.3).sin();
        for i in 0..4 {
            positions.extend([i as f32 * 0.001, y, 0.0]);
        }
        positions.extend([5.0, -y, 0.0]);
    }
    let s = Scene { frames, nodes: 5, positions: positions.into(), frame_rate: 30.0, ..Default::default() };
    let (enc, _) = check(&tc_its::TcIts, &s, 0.01);
    assert_eq!(enc.info.clusters, Some(2));
}

#[test]
fn generic_lands_on_the_grid_and_picks_second_order_for_smooth_motion() {
    let frames = 50;
    let positions: Vec<f32> = (0..frames).flat_map(|f| {
        let t = f as f32 / 30.0;
        [t * t * 3.0, 1.0 + t, 0.5]
    }).collect();
    let s = Scene { frames, nodes: 1, positions: positions.into(), frame_rate: 30.0, ..Default::default() };
    let g = generic::Generic::zstd();
    let (enc, _) = check(&g, &s, 0.001);
    // Second-order residuals of a parabola are tiny: the stream is far below raw size.
    assert!(enc.bytes.len() < frames * 12 / 4, "{} bytes", enc.bytes.len());
}
