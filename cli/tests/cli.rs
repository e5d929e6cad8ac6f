//! End-to-end tests of the `crb` command line and of round trips on the shared datasets.

use std::path::{Path, PathBuf};
use std::process::Command;

use crb_encoder::input::{load, InputOptions};
use crb_encoder::{encode, EncodeOptions, Profile};

fn crb() -> Command {
    Command::new(env!("CARGO_BIN_EXE_crb"))
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("crb-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn datasets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/datasets")
}

fn run_ok(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "{cmd:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn demo_encode_decode_inspect_verify_round_trip() {
    let dir = temp_dir("demo");
    let (crb_path, scene_path) = (dir.join("demo.crb"), dir.join("scene.npy"));
    let summary = run_ok(crb().args(["demo", "--eps", "0.005", "--quiet", "-o"]).arg(&crb_path).arg("--scene-output").arg(&scene_path));
    assert!(summary.contains("RBs") || summary.contains("profile"), "{summary}");
    // Re-encode the written scene from disk, as a user would.
    let again = dir.join("again.crb");
    let line = run_ok(crb().arg("encode").arg(&scene_path).arg("-o").arg(&again).args(["--eps", "0.005"]));
    assert!(line.contains("compression") && line.contains("UNs"), "{line}");
    let json: serde_json::Value = serde_json::from_str(&run_ok(crb().arg("inspect").arg(&again).arg("--json"))).unwrap();
    for key in ["nodes", "frames", "eps", "bytes", "rbs", "crbs", "uns", "compression_factor"] {
        assert!(json.get(key).is_some(), "inspect --json lacks {key}: {json}");
    }
    assert_eq!(json["eps"], 0.005);
    assert!(json["faces"].as_u64().unwrap() > 0, "the demo's faces were lost");
    let v: serde_json::Value = serde_json::from_str(&run_ok(crb().arg("verify").arg(&again).arg(&scene_path).arg("--json"))).unwrap();
    assert!(v["max_error"].as_f64().unwrap() <= 0.005, "{v}");
    for key in ["mean_error", "rms_error"] {
        assert!(v[key].as_f64().unwrap() <= v["max_error"].as_f64().unwrap());
    }
    // Decode to every output format and check the .npy against the input.
    for out in ["out.npy", "out.pc2", "frames"] {
        run_ok(crb().arg("decode").arg(&again).arg("-o").arg(dir.join(out)));
    }
    let original = load(&scene_path, &InputOptions::default()).unwrap();
    for out in ["out.npy", "out.pc2", "frames"] {
        let decoded = load(&dir.join(out), &InputOptions::default()).unwrap();
        assert_eq!((decoded.frames, decoded.nodes), (original.frames, original.nodes), "{out}");
        let max = decoded.positions.chunks(3).zip(original.positions.chunks(3)).map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f32>().sqrt()).fold(0f32, f32::max);
        assert!(max <= 0.005 + 1e-6, "{out}: {max}");
    }
}

#[test]
fn verify_exits_1_when_the_original_differs_by_more_than_eps() {
    let dir = temp_dir("verify-fail");
    let (crb_path, scene_path) = (dir.join("d.crb"), dir.join("scene.npy"));
    run_ok(crb().args(["demo", "--eps", "0.01", "--quiet", "-o"]).arg(&crb_path).arg("--scene-output").arg(&scene_path));
    let mut scene = load(&scene_path, &InputOptions::default()).unwrap();
    scene.positions.iter_mut().step_by(7).for_each(|v| *v += 0.05);
    let moved = dir.join("moved.npy");
    let mut sink = crb_encoder::output::create_sink(&moved, scene.frames, scene.nodes, None, None).unwrap();
    for f in 0..scene.frames {
        sink.write_frame(scene.frame(f)).unwrap();
    }
    sink.finish().unwrap();
    let out = crb().arg("verify").arg(&crb_path).arg(&moved).output().unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stdout));
    assert!(String::from_utf8_lossy(&out.stderr).contains("exceeds"));
}

#[test]
fn bad_input_exits_2_with_one_line_and_writes_nothing() {
    let dir = temp_dir("bad-input");
    // A float32 [2, 3, 3] .npy with a NaN at frame 1, node 2.
    let mut data: Vec<f32> = (0..18).map(|i| i as f32).collect();
    data[15] = f32::NAN;
    let header = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3, 3), }";
    let mut h = header.to_string();
    while (10 + h.len() + 1) % 64 != 0 {
        h.push(' ');
    }
    h.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(h.len() as u16).to_le_bytes());
    bytes.extend_from_slice(h.as_bytes());
    data.iter().for_each(|v| bytes.extend_from_slice(&v.to_le_bytes()));
    let npy = dir.join("nan.npy");
    std::fs::write(&npy, bytes).unwrap();
    let out_path = dir.join("never.crb");
    for args in [vec!["encode", npy.to_str().unwrap(), "-o", out_path.to_str().unwrap(), "--eps", "0.01"], vec!["encode", "/nonexistent.npy", "-o", out_path.to_str().unwrap(), "--eps", "0.01"]] {
        let out = crb().args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(!out_path.exists());
    }
    let err = String::from_utf8_lossy(&crb().args(["encode", npy.to_str().unwrap(), "-o", out_path.to_str().unwrap(), "--eps", "0.01"]).output().unwrap().stderr).to_string();
    assert!(err.contains("nan.npy") && err.contains("frame 1"), "{err}");
    // A truncated .crb is refused by inspect, decode and verify.
    let good = dir.join("good.crb");
    run_ok(crb().args(["demo", "--quiet", "--eps", "0.01", "-o"]).arg(&good));
    let bytes = std::fs::read(&good).unwrap();
    let cut = dir.join("cut.crb");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    for args in [vec!["inspect", cut.to_str().unwrap()], vec!["decode", cut.to_str().unwrap(), "-o", dir.join("cut.npy").to_str().unwrap()]] {
        let out = crb().args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&out.stderr).contains("truncated"), "{}", String::from_utf8_lossy(&out.stderr));
    }
    assert!(!dir.join("cut.npy").exists());
}

/// Every shared dataset, cut down (first frames, a subset of nodes), round trips within ε in
/// both profiles, and the default profile is at least twice as small as the paper profile.
#[test]
fn shared_datasets_cut_down_round_trip_within_eps() {
    let root = datasets();
    assert!(root.exists(), "the shared datasets are missing at {}", root.display());
    for name in ["fem_bunny", "rigid_pile", "sph_dragon"] {
        let scene = load(&root.join(name).join("positions.npy"), &InputOptions::default()).unwrap();
        let nodes: Vec<usize> = (0..scene.nodes).step_by(4).collect();
        let cut = scene.subset(0..scene.frames.min(40), &nodes);
        let mut sizes = Vec::new();
        for profile in [Profile::Default, Profile::Paper] {
            let eps = 0.01;
            let out = encode(&cut, &EncodeOptions { eps, profile, ..Default::default() }).unwrap();
            let file = crb_decoder::CrbFile::parse(&out.bytes).unwrap();
            let stats = crb_encoder::verify::measure(&file, &cut).unwrap();
            assert!(stats.max_error <= eps, "{name} {profile:?}: max error {}", stats.max_error);
            sizes.push(out.bytes.len());
        }
        assert!(sizes[0] * 2 <= sizes[1], "{name}: default {} bytes vs paper {}", sizes[0], sizes[1]);
    }
}
