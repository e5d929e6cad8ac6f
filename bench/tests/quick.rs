//! The quick mode end to end on a tiny synthetic scene: every method, the checks, the JSON,
//! the Markdown sections and the figures. Keeps the bench from rotting without needing the
//! shared datasets.

use crb_bench::report::{self, Meta, Output};
use crb_bench::run::{self, Config, Dataset, Status, RBD_TIMEOUT_QUICK_S};
use crb_bench::synthetic::{scene, Recipe};

#[test]
fn quick_mode_runs_every_method_and_writes_the_report() {
    // 48 frames and every 8th node are kept: the cut itself is exercised too.
    let s = scene(Recipe { frames: 48, per_body: 160, particles: 80, noise: 0.002, drift: 0.01 }, 7);
    let d = Dataset::new("synthetic".into(), String::new(), s, true);
    assert_eq!(d.scene.frames, run::QUICK_FRAMES);
    assert_eq!(d.scene.nodes, d.full_shape.1.div_ceil(run::QUICK_NODE_STEP));
    let cfg = Config { quick: true, rbd_timeout_s: RBD_TIMEOUT_QUICK_S, progress: false, ..Config::default() };
    let res = run::run(&[d], &cfg);

    let methods = crb_bench::methods::all();
    // Lossless methods once, lossy ones at each ε.
    let want: usize = methods.iter().map(|m| if m.lossless() { 1 } else { cfg.eps_mm.len() }).sum();
    assert_eq!(res.records.len(), want);
    for r in &res.records {
        assert_eq!(r.status, Status::Ok, "{} at {:?} mm: {}", r.method, r.eps_mm, run::outcome(r));
        let e = r.errors_mm.as_ref().unwrap();
        if let Some(eps) = r.eps_mm {
            assert!(e.stats.max_error <= eps, "{}: {} mm > {eps} mm", r.method, e.stats.max_error);
        } else {
            assert_eq!(e.inexact, 0);
        }
        assert!(r.compression_factor.unwrap() > 0.5);
    }
    let crb = res.get("synthetic", report::CRB_PAPER, 10.0).unwrap();
    assert_eq!(crb.info.live_crbs_per_frame.len(), run::QUICK_FRAMES);
    assert!(!crb.info.stage_seconds.is_empty());

    let dir = std::env::temp_dir().join(format!("crb-bench-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("BENCHMARKS.md"), "# Benchmarks\n\nhand-written intro\n").unwrap();
    let out = Output::standard(&dir, true);
    let meta = Meta::collect(&dir);
    report::write(&res, &meta, &out).unwrap();
    // Twice: the second run replaces the generated section instead of adding one.
    report::write(&res, &meta, &out).unwrap();
    let md = std::fs::read_to_string(&out.markdown).unwrap();
    assert!(md.starts_with("# Benchmarks\n\nhand-written intro\n"));
    assert_eq!(md.matches("<!-- bench-quick:begin -->").count(), 1);
    for needle in ["Table 1", "Table 2", "Table 3", "Decode time", "RBD+ITS", "crb paper", "Figure 14", "Figure 12", "quick-fig14-synthetic.svg"] {
        assert!(md.contains(needle), "BENCHMARKS.md lacks {needle:?}");
    }
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out.json).unwrap()).unwrap();
    assert_eq!(json["records"].as_array().unwrap().len(), want);
    assert!(json["meta"]["cpu"].is_string());
    for f in ["quick-fig14-synthetic.svg", "quick-fig12-synthetic.svg"] {
        let svg = std::fs::read_to_string(out.figures.join(f)).unwrap();
        // Both conditions hold for every figure: an SVG document that draws data.
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"), "{f}");
        assert!(svg.contains("<polyline") || svg.contains("<rect x="), "{f}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_time_out_is_recorded_not_skipped() {
    let s = scene(Recipe::default(), 3);
    let d = Dataset::new("t".into(), String::new(), s, false);
    let cfg = Config { eps_mm: vec![10.0], rbd_timeout_s: 0.0, only: vec!["RBD+ITS".into(), "crb paper".into()], progress: false, ..Config::default() };
    let res = run::run(&[d], &cfg);
    let r = res.get("t", "RBD+ITS", 10.0).unwrap();
    assert!(matches!(r.status, Status::TimedOut { .. }), "{:?}", r.status);
    let md = report::markdown(&res, &Meta::collect(std::path::Path::new(".")), "figures", "");
    assert!(md.contains("time-out (>0 s)"));
    assert!(md.contains("> "), "speed-up lower bound shown");
}
