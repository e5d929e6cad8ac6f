//! End-to-end tests of the `crb` command line and of round trips on the shared datasets.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use crb_decoder::CrbFile;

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

/// A version 1.0 `.npy` file: `descr` (`<f4`, `<f8`), `shape`, then the little-endian data.
fn npy_bytes(descr: &str, shape: &[usize], data: impl IntoIterator<Item = u8>) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
    let mut h = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': ({}), }}", dims.join(", "));
    while (10 + h.len() + 1) % 64 != 0 {
        h.push(' ');
    }
    h.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(h.len() as u16).to_le_bytes());
    bytes.extend_from_slice(h.as_bytes());
    bytes.extend(data);
    bytes
}

fn run_err(cmd: &mut Command) -> (Option<i32>, String) {
    let out = cmd.output().unwrap();
    (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// Every decoded position of `file` against `positions` (frame-major xyz, as given), in f64,
/// by this test's own arithmetic rather than the encoder's `verify`.
fn max_error(file: &CrbFile, positions: &[f64]) -> f64 {
    let h = file.header();
    let mut buf = vec![0f32; h.nodes as usize * 3];
    let mut max = 0f64;
    for f in 0..h.frames {
        file.frame_into(f, &mut buf).unwrap();
        let given = &positions[f as usize * buf.len()..][..buf.len()];
        for (d, x) in buf.chunks(3).zip(given.chunks(3)) {
            let e = (0..3).map(|a| (f64::from(d[a]) - x[a]).powi(2)).sum::<f64>().sqrt();
            assert!(e.is_finite());
            max = max.max(e);
        }
    }
    max
}

/// Names in `dir` that do not start with a dot (killed writers may leave hidden temporaries).
fn visible(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).filter(|n| !n.starts_with('.')).collect();
    names.sort();
    names
}

#[test]
fn demo_encode_decode_inspect_verify_round_trip() {
    let dir = temp_dir("demo");
    let (crb_path, scene_path) = (dir.join("demo.crb"), dir.join("scene.npy"));
    let inspect = run_ok(crb().args(["demo", "--eps", "0.005", "--quiet", "-o"]).arg(&crb_path).arg("--scene-output").arg(&scene_path));
    let demo = crb_encoder::procedural::demo_scene();
    // --quiet drops the summary; what is left is `inspect`, whose counts are the scene's.
    assert!(inspect.starts_with(&format!("{}: crb {}.", crb_path.display(), crb_decoder::format::VERSION_MAJOR)), "{inspect}");
    assert!(inspect.contains(&format!("\n  {} nodes × {} frames at 30 fps, ε = 0.005 m\n", demo.nodes, demo.frames)), "{inspect}");
    // Re-encode the written scene from disk, as a user would.
    let again = dir.join("again.crb");
    let line = run_ok(crb().arg("encode").arg(&scene_path).arg("-o").arg(&again).args(["--eps", "0.005"]));
    assert_eq!(line.lines().count(), 1, "{line}");
    let bytes = std::fs::metadata(&again).unwrap().len();
    assert!(line.starts_with(&format!("{} nodes × {} frames: ", demo.nodes, demo.frames)), "{line}");
    assert!(line.contains(&format!("; {bytes} bytes, compression ")), "{line}");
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
    // Into their own directory: the .npy's sidecars would otherwise meet the scene's.
    let dir = dir.join("decoded");
    std::fs::create_dir(&dir).unwrap();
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
    let npy = dir.join("nan.npy");
    std::fs::write(&npy, npy_bytes("<f4", &[2, 3, 3], data.iter().flat_map(|v| v.to_le_bytes()))).unwrap();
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

/// SIGKILL at spread-out moments of `crb encode` and `crb decode`: each time the output is the
/// old complete file or the new complete one, never a truncated file under the final name.
#[test]
fn sigkill_during_encode_or_decode_leaves_the_old_file_or_a_complete_new_one() {
    let dir = temp_dir("sigkill");
    let (old_crb, scene_path) = (dir.join("old.crb"), dir.join("scene.npy"));
    run_ok(crb().args(["demo", "--eps", "0.01", "--quiet", "-o"]).arg(&old_crb).arg("--scene-output").arg(&scene_path));
    let scene = load(&scene_path, &InputOptions::default()).unwrap();
    let given: Vec<f64> = scene.positions.iter().map(|&v| f64::from(v)).collect();
    let out = dir.join("out.crb");
    let encode = |out: &Path| {
        let mut cmd = crb();
        cmd.arg("encode").arg(&scene_path).arg("-o").arg(out).args(["--eps", "0.004", "--quiet", "--backend", "cpu"]);
        cmd
    };
    let decode_to = dir.join("decoded");
    std::fs::create_dir(&decode_to).unwrap();
    let npy = decode_to.join("out.npy");
    let decode = |out: &Path| {
        let mut cmd = crb();
        cmd.arg("decode").arg(dir.join("new.crb")).arg("-o").arg(out).arg("--force");
        cmd
    };
    // Unkilled runs: how long each takes, and the new files to expect.
    let t0 = Instant::now();
    run_ok(&mut encode(&dir.join("new.crb")));
    let encode_time = t0.elapsed();
    let t0 = Instant::now();
    run_ok(&mut decode(&decode_to.join("new.npy")));
    let decode_time = t0.elapsed();
    let new_npy = std::fs::read(decode_to.join("new.npy")).unwrap();
    run_ok(crb().arg("decode").arg(&old_crb).arg("-o").arg(&npy).arg("--force"));
    let old_npy = std::fs::read(&npy).unwrap();
    let old_crb = std::fs::read(&old_crb).unwrap();
    std::fs::write(&out, &old_crb).unwrap();
    let (mut saw_old, mut saw_new) = (0, 0);
    let mut rng = crb_decoder::rng::SplitMix64::new(u64::from(std::process::id()));
    for attempt in 0..12 {
        let jitter = rng.next_f64();
        let (mut cmd, time) = if attempt % 2 == 0 { (encode(&out), encode_time) } else { (decode(&npy), decode_time) };
        let mut child = cmd.stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
        std::thread::sleep(time.mul_f64(1.2 * jitter));
        let _ = child.kill();
        child.wait().unwrap();
        if attempt % 2 == 0 {
            let bytes = std::fs::read(&out).unwrap();
            if bytes == old_crb {
                saw_old += 1;
            } else {
                let file = CrbFile::parse(&bytes).unwrap_or_else(|e| panic!("attempt {attempt}: a killed encode left a broken file: {e}"));
                assert_eq!(file.header().eps, 0.004);
                assert!(max_error(&file, &given) <= 0.004);
                saw_new += 1;
                std::fs::write(&out, &old_crb).unwrap();
            }
        } else {
            let bytes = std::fs::read(&npy).unwrap();
            if bytes == old_npy {
                saw_old += 1;
            } else {
                assert!(bytes == new_npy, "attempt {attempt}: a killed decode left {} bytes, neither the old {} nor the new {}", bytes.len(), old_npy.len(), new_npy.len());
                saw_new += 1;
                std::fs::write(&npy, &old_npy).unwrap();
            }
        }
        assert_eq!(visible(&dir), ["colors.npy", "decoded", "faces.npy", "new.crb", "old.crb", "out.crb", "scene.npy"]);
        assert_eq!(visible(&decode_to), ["colors.npy", "faces.npy", "new.npy", "out.npy"]);
    }
    assert_eq!(saw_old + saw_new, 12);
}

#[test]
fn encode_refuses_an_output_that_is_its_input_by_any_name() {
    let dir = temp_dir("same-file");
    let scene = dir.join("x.npy");
    run_ok(crb().args(["demo", "--eps", "0.01", "--quiet", "-o"]).arg(dir.join("d.crb")).arg("--scene-output").arg(&scene));
    let before = std::fs::read(&scene).unwrap();
    std::fs::hard_link(&scene, dir.join("link.npy")).unwrap();
    for output in [scene.clone(), dir.join(".").join("x.npy"), dir.join("link.npy")] {
        let (code, err) = run_err(crb().arg("encode").arg(&scene).arg("-o").arg(&output).args(["--eps", "0.01", "--quiet"]));
        assert_eq!(code, Some(2), "{}: {err}", output.display());
        assert!(err.contains("the output is the input"), "{err}");
    }
    // Companion files given on the command line are inputs too.
    let (code, err) = run_err(crb().arg("encode").arg(&scene).arg("-o").arg(dir.join("faces.npy")).arg("--faces").arg(dir.join("faces.npy")).args(["--eps", "0.01"]));
    assert_eq!(code, Some(2), "{err}");
    assert_eq!(std::fs::read(&scene).unwrap(), before);
}

#[test]
fn decode_refuses_to_replace_different_sidecars_or_a_full_directory_without_force() {
    let dir = temp_dir("sidecars");
    let crb_path = dir.join("d.crb");
    run_ok(crb().args(["demo", "--eps", "0.01", "--quiet", "-o"]).arg(&crb_path));
    std::fs::write(dir.join("faces.npy"), b"someone else's faces").unwrap();
    let (code, err) = run_err(crb().arg("decode").arg(&crb_path).arg("-o").arg(dir.join("positions.npy")));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("faces.npy: exists and would be replaced") && err.contains("--force"), "{err}");
    assert_eq!(std::fs::read(dir.join("faces.npy")).unwrap(), b"someone else's faces");
    assert!(!dir.join("positions.npy").exists());
    // With --force it is replaced; a second decode writes identical sidecars and needs no --force.
    run_ok(crb().arg("decode").arg(&crb_path).arg("-o").arg(dir.join("positions.npy")).arg("--force"));
    run_ok(crb().arg("decode").arg(&crb_path).arg("-o").arg(dir.join("positions.npy")));
    let frames = dir.join("frames");
    std::fs::create_dir(&frames).unwrap();
    std::fs::write(frames.join("mine.txt"), b"keep").unwrap();
    let (code, err) = run_err(crb().arg("decode").arg(&crb_path).arg("-o").arg(&frames));
    assert_eq!(code, Some(2), "{err}");
    assert_eq!(visible(&frames), ["mine.txt"]);
    let help = run_ok(crb().args(["decode", "--help"]));
    assert!(help.contains("faces.npy") && help.contains("--force"), "{help}");
}

/// A file whose error against the float64 original is over ε, though against the narrowed
/// float32 copy plus a per-axis narrowing term it looked within ε: verify must fail it.
#[test]
fn verify_measures_a_float64_original_in_float64() {
    let dir = temp_dir("verify-f64");
    let mut scene = crb_encoder::procedural::demo_scene();
    // At 600..900 every float32 is a multiple of u = 2^-14.
    scene.positions.iter_mut().for_each(|v| *v += 750.0);
    let eps = 1e-3;
    let out = encode(&scene, &EncodeOptions { eps, ..Default::default() }).unwrap();
    let crb_path = dir.join("s.crb");
    std::fs::write(&crb_path, &out.bytes).unwrap();
    let file = CrbFile::parse(&out.bytes).unwrap();
    // Original = decoded + (9u + s) on every axis: it narrows to decoded + 9u, so a per-axis
    // term gives √3·9u + s = 9.8e-4 ≤ ε, while the true distance is √3·(9u + s) = 1.0035e-3.
    let (u, s) = (2f64.powi(-14), 3.0e-5);
    let mut original = Vec::new();
    let mut buf = vec![0f32; scene.nodes * 3];
    for f in 0..scene.frames as u32 {
        file.frame_into(f, &mut buf).unwrap();
        original.extend(buf.iter().map(|&d| f64::from(d) + 9.0 * u + s));
    }
    let true_error = max_error(&file, &original);
    assert!(true_error > eps, "{true_error}");
    let npy = dir.join("original.npy");
    std::fs::write(&npy, npy_bytes("<f8", &[scene.frames, scene.nodes, 3], original.iter().flat_map(|v| v.to_le_bytes()))).unwrap();
    let (code, err) = run_err(crb().arg("verify").arg(&crb_path).arg(&npy));
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("s.crb: max error") && err.contains("exceeds"), "{err}");
}

#[test]
fn units_longer_than_32_bytes_are_refused_before_encoding() {
    let dir = temp_dir("units");
    for len in [33, 300] {
        let units = "u".repeat(len);
        let (code, err) = run_err(crb().args(["demo", "--eps", "0.01", "--quiet", "--units", &units, "-o"]).arg(dir.join("d.crb")));
        assert_eq!(code, Some(2), "{err}");
        assert!(err.contains(&format!("the unit name is {len} bytes long; the format stores at most 32")), "{err}");
        assert!(!err.contains("internal error"), "{err}");
    }
    let out = run_ok(crb().args(["demo", "--eps", "0.01", "--quiet", "--units", &"u".repeat(32), "-o"]).arg(dir.join("d.crb")));
    assert!(out.contains(&format!("ε = 0.01 {}", "u".repeat(32))), "{out}");
}

#[test]
fn threads_beyond_four_per_core_are_refused() {
    let dir = temp_dir("threads");
    for n in ["100000", "0"] {
        let (code, err) = run_err(crb().args(["demo", "--eps", "0.01", "--quiet", "--threads", n, "-o"]).arg(dir.join("d.crb")));
        assert_eq!(code, Some(2), "{err}");
        assert!(err.contains(&format!("--threads {n}: give 1 to ")), "{err}");
    }
    assert!(!dir.join("d.crb").exists());
}

#[test]
fn inspect_into_a_full_disk_fails_and_into_a_closed_pipe_succeeds_quietly() {
    let dir = temp_dir("stdout");
    let crb_path = dir.join("d.crb");
    run_ok(crb().args(["demo", "--eps", "0.01", "--quiet", "-o"]).arg(&crb_path));
    for json in [false, true] {
        let full = std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
        let mut cmd = crb();
        cmd.arg("inspect").arg(&crb_path).stdout(full);
        if json {
            cmd.arg("--json");
        }
        let (code, err) = run_err(&mut cmd);
        assert_eq!(code, Some(2), "{err}");
        assert_eq!(err.trim(), "crb: error: cannot write to standard output: No space left on device (os error 28)");
        // A reader that closes the pipe before crb writes: EPIPE, which is no error.
        let mut child = crb().arg("inspect").arg(&crb_path).arg("--json").stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
        drop(child.stdout.take());
        let out = child.wait_with_output().unwrap();
        assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
        assert!(out.stderr.is_empty(), "{}", String::from_utf8_lossy(&out.stderr));
    }
}

#[test]
fn epsilon_too_small_names_the_file_and_prints_short_numbers() {
    let dir = temp_dir("eps-small");
    let npy = dir.join("huge.npy");
    let data: Vec<f32> = vec![1e38, 0.0, 0.0, 0.0, 1e38, 0.0, 0.5e38, 0.5e38, 0.0];
    std::fs::write(&npy, npy_bytes("<f4", &[1, 3, 3], data.iter().flat_map(|v| v.to_le_bytes()))).unwrap();
    let (code, err) = run_err(crb().arg("encode").arg(&npy).arg("-o").arg(dir.join("h.crb")).args(["--eps", "0.01"]));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.starts_with(&format!("crb: error: {}: error bound 1e-2 is too small for this scene", npy.display())), "{err}");
    assert!(err.contains("magnitude up to 1.000e38"), "{err}");
    let longest_number = err.split(|c: char| !c.is_ascii_digit()).map(str::len).max().unwrap();
    assert!(longest_number < 8, "{err}");
}

/// `--backend auto` on a scene large enough for it to look for a GPU, with no
/// `XDG_RUNTIME_DIR`: Mesa's probe used to print "error: XDG_RUNTIME_DIR is invalid…" twice
/// on the standard error of a successful encode.
#[test]
fn auto_backend_probe_prints_no_mesa_noise_without_xdg_runtime_dir() {
    let dir = temp_dir("xdg");
    // A 16 × 8 × 8 grid of points sliding along x: 1024 nodes × 1024 frames = 2^20 node-frames,
    // the smallest scene `auto` considers a GPU for.
    let (frames, nodes) = (1024usize, 1024usize);
    let data = (0..frames).flat_map(|f| (0..nodes).flat_map(move |n| [(n % 16) as f32 * 0.1 + f as f32 * 0.001, (n / 16 % 8) as f32 * 0.1, (n / 128) as f32 * 0.1]));
    let path = dir.join("slide.npy");
    std::fs::write(&path, npy_bytes("<f4", &[frames, nodes, 3], data.flat_map(f32::to_le_bytes))).unwrap();
    let out = crb()
        .args(["encode", path.to_str().unwrap(), "-o", dir.join("slide.crb").to_str().unwrap(), "--eps", "0.01", "--backend", "auto"])
        .env_remove("XDG_RUNTIME_DIR")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(!stderr.contains("XDG_RUNTIME_DIR"), "{stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.starts_with("1024 nodes × 1024 frames: 1 RBs"), "the summary line: {stdout}");
}

#[test]
fn decode_to_pvd_and_encode_it_again_round_trips() {
    let dir = temp_dir("pvd");
    let (first, pvd, second) = (dir.join("a.crb"), dir.join("out.pvd"), dir.join("b.crb"));
    run_ok(crb().args(["demo", "--eps", "0.01", "--quiet", "-o"]).arg(&first));
    run_ok(crb().arg("decode").arg(&first).arg("-o").arg(&pvd));
    assert_eq!(visible(&dir), ["a.crb", "out", "out.pvd"]);
    assert!(dir.join("out/frame_00000.vtp").is_file());
    run_ok(crb().args(["encode", "--eps", "0.01", "--quiet"]).arg(&pvd).arg("-o").arg(&second));
    let (a, b) = (std::fs::read(&first).unwrap(), std::fs::read(&second).unwrap());
    let (a, b) = (CrbFile::parse(&a).unwrap(), CrbFile::parse(&b).unwrap());
    assert_eq!((a.header().frames, a.header().nodes), (b.header().frames, b.header().nodes));
    assert_eq!((a.faces(), a.colors()), (b.faces(), b.colors()));
    // A second decode into the same place refuses to replace the frame folder without --force.
    let (code, stderr) = run_err(crb().arg("decode").arg(&first).arg("-o").arg(&pvd));
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("--force"), "{stderr}");
    run_ok(crb().arg("decode").arg(&first).arg("-o").arg(&pvd).arg("--force"));
}

#[test]
fn export_glb_and_encode_it_back_within_eps() {
    let dir = temp_dir("gltf");
    let crb_path = dir.join("demo.crb");
    run_ok(crb().args(["demo", "-q", "--backend", "cpu", "--eps", "0.01", "-o"]).arg(&crb_path));
    let glb = dir.join("demo.glb");
    let out = run_ok(crb().arg("export").arg(&crb_path).arg("-o").arg(&glb));
    assert!(out.contains("joints") && out.contains("unassigned nodes"), "{out}");
    assert_eq!(&std::fs::read(&glb).unwrap()[..4], b"glTF");
    run_ok(crb().arg("export").arg(&crb_path).arg("-o").arg(dir.join("demo.gltf")));
    assert!(dir.join("demo.bin").is_file());
    // And back: the glb's animation sampled at 30 fps, encoded, verified against the original.
    let again = dir.join("again.crb");
    run_ok(crb().arg("encode").arg(&glb).args(["--fps", "30", "-q", "--backend", "cpu", "--eps", "0.01", "-o"]).arg(&again));
    let first = CrbFile::parse(&std::fs::read(&crb_path).unwrap()).unwrap();
    let second = CrbFile::parse(&std::fs::read(&again).unwrap()).unwrap();
    assert_eq!((second.header().frames, second.header().nodes), (first.header().frames, first.header().nodes));
    let (mut a, mut b) = (vec![0f32; first.header().nodes as usize * 3], vec![0f32; first.header().nodes as usize * 3]);
    for f in 0..first.header().frames {
        first.frame_into(f, &mut a).unwrap();
        second.frame_into(f, &mut b).unwrap();
        for (p, q) in a.chunks_exact(3).zip(b.chunks_exact(3)) {
            let d = (0..3).map(|k| f64::from(p[k] - q[k]).powi(2)).sum::<f64>().sqrt();
            assert!(d <= 0.01 + 1e-4, "frame {f}: {d}");
        }
    }
    // Its one animation, listed without -o or --eps, and chosen by name, by index and as `all`.
    let list = run_ok(crb().arg("encode").arg(&glb).arg("--list-animations"));
    assert!(list.starts_with("0 \"crb\" (") && list.ends_with(" s)\n") && list.lines().count() == 1, "{list}");
    for choice in ["crb", "0", "all"] {
        run_ok(crb().arg("encode").arg(&glb).args(["--animation", choice, "-q", "--backend", "cpu", "--eps", "0.01", "-o"]).arg(&again));
    }
    let (code, err) = run_err(crb().arg("encode").arg(&glb).args(["--animation", "walk", "--eps", "0.01", "-o"]).arg(&again));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("no animation named \"walk\"") && err.contains("0 \"crb\"") && err.trim().lines().count() == 1, "{err}");
    let (code, err) = run_err(crb().arg("encode").arg(&glb).arg("-o").arg(&again));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--eps E") && err.contains("--eps-rel R"), "{err}");
}

#[test]
fn export_refusals_and_bad_gltf_are_one_line_exit_2() {
    let dir = temp_dir("gltf-bad");
    let points = Path::new(env!("CARGO_MANIFEST_DIR")).join("../format-spec/vectors/two_boxes.crb");
    let out = dir.join("x.glb");
    let (code, err) = run_err(crb().arg("export").arg(&points).arg("-o").arg(&out));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("two_boxes.crb") && err.contains("no faces") && err.trim().lines().count() == 1, "{err}");
    assert!(!out.exists());
    let junk = dir.join("junk.glb");
    std::fs::write(&junk, b"glTF\x02\x00\x00\x00garbage").unwrap();
    let (code, err) = run_err(crb().arg("encode").arg(&junk).args(["--eps", "0.01", "-o"]).arg(dir.join("y.crb")));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("junk.glb") && err.trim().lines().count() == 1, "{err}");
    assert!(!dir.join("y.crb").exists());
}

/// The shared table of bad encode options (tests/encode_request_cases.json, also read by the
/// service's and the Python package's tests): each is refused with exit code 2 and its message,
/// before the input is read.
#[test]
fn bad_encode_options_are_refused_with_the_messages_the_service_and_python_give() {
    let table = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/encode_request_cases.json")).unwrap();
    let table: serde_json::Value = serde_json::from_str(&table).unwrap();
    let dir = temp_dir("request");
    let out = dir.join("x.crb");
    for case in table["cases"].as_array().unwrap() {
        let mut cmd = crb();
        cmd.arg("encode").arg(dir.join("missing.npy")).arg("-o").arg(&out);
        for (name, value) in case["options"].as_object().unwrap() {
            cmd.arg(format!("--{}={}", name.replace('_', "-"), value.as_str().unwrap()));
        }
        let (code, err) = run_err(&mut cmd);
        let want = case["message"].as_str().unwrap();
        assert_eq!(code, Some(2), "{}: {err}", case["id"]);
        assert!(err.contains(want) && err.trim().lines().count() == 1, "{}: {err:?} lacks {want:?}", case["id"]);
    }
    assert!(!out.exists());
}
