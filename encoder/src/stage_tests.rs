//! End-to-end checks of the stages on small procedural scenes with known answers.

use glam::{Quat, Vec3};

use crate::procedural::{box_points, rigid_scene, RigidPart};
use crate::{encode, EncodeOptions, Profile};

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
        assert!(out.report.errors.max_error <= 0.002);
    }
}
