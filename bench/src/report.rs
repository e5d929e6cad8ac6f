//! Writes a run's figures: `bench/results.json`, the generated sections of `BENCHMARKS.md`
//! and the SVG pictures under `bench/figures/`.
//!
//! In: [`Results`] and where the repository is. Out: files. The generated part of
//! `BENCHMARKS.md` sits between `<!-- bench:begin -->` and `<!-- bench:end -->` (quick runs:
//! `<!-- bench-quick:begin -->` / `<!-- bench-quick:end -->`), so hand-written text around it
//! survives a rerun. Every number comes from the run.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::Serialize;

use crate::measure::HISTOGRAM_BINS;
use crate::run::{Record, Results, Status};
use crate::svg::{bar_chart, line_chart, Bars, Series, EPS_COLORS};

/// Name of the crb method that stands for "the paper's method" in ratios.
pub const CRB_PAPER: &str = "crb paper";
/// Name of crb with its default profile.
pub const CRB_DEFAULT: &str = "crb default";
/// Name of crb's default profile with no rigid bodies (every node unassigned).
pub const CRB_NO_RBS: &str = "crb no RBs";
/// Name of the paper's main baseline.
pub const RBD: &str = "RBD+ITS";

/// The reference figures of `shared/datasets/README.md` for the generic codec with zstd
/// (compression factor at ε = 10, 50, 100 mm), quoted so that every run compares against them.
pub const GENERIC_REFERENCE: [(&str, [f64; 3]); 3] =
    [("fem_bunny", [17.6, 30.2, 42.6]), ("sph_dragon", [16.3, 24.4, 34.4]), ("rigid_pile", [45.3, 84.9, 118.0])];
/// ε values of [`GENERIC_REFERENCE`], mm.
pub const GENERIC_REFERENCE_EPS_MM: [f64; 3] = [10.0, 50.0, 100.0];

/// Facts about where and how the run happened.
#[derive(Clone, Debug, Serialize)]
pub struct Meta {
    /// CPU model (from /proc/cpuinfo).
    pub cpu: String,
    /// Logical CPUs available.
    pub cpus: usize,
    /// UTC date and time of the run.
    pub date: String,
    /// `git rev-parse HEAD`, with `-dirty` when the tree had changes.
    pub commit: String,
    /// The command line.
    pub command: String,
}

impl Meta {
    /// Collects the facts about this machine and checkout (`root` = repository root).
    pub fn collect(root: &Path) -> Meta {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|s| s.lines().find(|l| l.starts_with("model name")).and_then(|l| l.split(':').nth(1)).map(|s| s.trim().to_string()))
            .unwrap_or_else(|| "unknown CPU".into());
        let cpus = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
        let git = |args: &[&str]| {
            std::process::Command::new("git")
                .arg("-C")
                .arg(root)
                .args(args)
                .output()
                .ok()
                .filter(|o| o.status.success())
                .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        };
        let mut commit = git(&["rev-parse", "--short=12", "HEAD"]).unwrap_or_else(|| "unknown".into());
        if git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty()) {
            commit.push_str("-dirty");
        }
        let command = std::env::args().collect::<Vec<_>>().join(" ");
        Meta { cpu, cpus, date: utc_now(), commit, command }
    }
}

/// The current UTC time as `YYYY-MM-DD HH:MM UTC`.
pub fn utc_now() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    let (days, rem) = ((secs / 86400) as i64, secs % 86400);
    // Civil from days (Howard Hinnant's algorithm).
    let z = days + 719468;
    let era = z.div_euclid(146097);
    let doe = z - era * 146097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02} {:02}:{:02} UTC", rem / 3600, rem % 3600 / 60)
}

/// Where the outputs go.
#[derive(Clone, Debug)]
pub struct Output {
    /// `BENCHMARKS.md`.
    pub markdown: PathBuf,
    /// `results.json`.
    pub json: PathBuf,
    /// Folder of the SVG figures.
    pub figures: PathBuf,
    /// Marker tag: `bench` or `bench-quick`.
    pub tag: &'static str,
}

impl Output {
    /// The standard places under repository root `root`; quick runs get their own JSON,
    /// figure names and markers, so they never overwrite a full run's results.
    pub fn standard(root: &Path, quick: bool) -> Output {
        Output {
            markdown: root.join("BENCHMARKS.md"),
            json: root.join("bench").join(if quick { "results-quick.json" } else { "results.json" }),
            figures: root.join("bench").join("figures"),
            tag: if quick { "bench-quick" } else { "bench" },
        }
    }
}

#[derive(Serialize)]
struct JsonOut<'a> {
    meta: &'a Meta,
    #[serde(flatten)]
    results: &'a Results,
}

fn num(v: Option<f64>, prec: usize) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{v:.prec$}"),
        _ => "–".into(),
    }
}

/// A compact number: 3 significant digits, thousands without decimals.
fn sig(v: f64) -> String {
    if !v.is_finite() {
        return "–".into();
    }
    let a = v.abs();
    if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else if a >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

fn rate(v: Option<f64>) -> String {
    match v {
        Some(v) if v >= 1e6 => format!("{:.2} M", v / 1e6),
        Some(v) if v >= 1e3 => format!("{:.1} k", v / 1e3),
        Some(v) => format!("{v:.0}"),
        None => "–".into(),
    }
}

/// The table cell of a record: `f(record)` when it ran, else why not.
fn cell(r: Option<&Record>, f: impl Fn(&Record) -> String) -> String {
    match r {
        None => "n/a".into(),
        Some(r) => match &r.status {
            Status::Ok => f(r),
            Status::BoundViolated => format!("{} ⚠ >ε", f(r)),
            Status::TimedOut { limit_s, .. } => format!("time-out (>{limit_s:.0} s)"),
            Status::Failed { .. } => "failed".into(),
        },
    }
}

fn ok(r: Option<&Record>) -> Option<&Record> {
    r.filter(|r| matches!(r.status, Status::Ok | Status::BoundViolated))
}

/// The generated Markdown section (without markers); `fig_rel` = figure folder relative to
/// the Markdown file.
pub fn markdown(res: &Results, meta: &Meta, fig_rel: &str, fig_prefix: &str) -> String {
    let mut md = String::new();
    let lossy: Vec<&String> = res.methods.iter().filter(|m| res.records.iter().any(|r| &r.method == *m && r.eps_mm.is_some())).collect();
    let lossless: Vec<&String> = res.methods.iter().filter(|m| !lossy.contains(m)).collect();
    let _ = writeln!(md, "_Generated by `crb-bench`{}; do not edit between the markers._\n", if res.quick { " in --quick mode (cut-down data)" } else { "" });
    let _ = writeln!(md, "- Machine: {} ({} CPUs available)", meta.cpu, meta.cpus);
    let _ = writeln!(md, "- Date: {}", meta.date);
    let _ = writeln!(md, "- Commit: `{}`", meta.commit);
    let _ = writeln!(md, "- Command: `{}`", meta.command);
    let _ = writeln!(md, "- Whole run: {:.0} s; RBD+ITS time-out: {:.0} s per dataset and ε", res.total_s, res.rbd_timeout_s);
    let _ = writeln!(md, "- Error bound ε in millimetres on scenes in metres; every error is measured on the decoded output, every node at every frame.\n");

    let _ = writeln!(md, "| dataset | frames × nodes measured | full dataset | bounding-box diagonal |");
    let _ = writeln!(md, "| --- | --- | --- | --- |");
    for d in &res.datasets {
        let _ = writeln!(md, "| {} | {} × {} | {} × {} | {:.2} m |", d.name, d.frames, d.nodes, d.full_frames, d.full_nodes, d.diagonal);
    }
    md.push('\n');

    let rows = |md: &mut String, head: &[String], row: &dyn Fn(&str, f64) -> Vec<String>| {
        let _ = writeln!(md, "| dataset | ε (mm) | {} |", head.join(" | "));
        let _ = writeln!(md, "| --- | --- |{}", " --- |".repeat(head.len()));
        for d in &res.datasets {
            for &e in &res.eps_mm {
                let _ = writeln!(md, "| {} | {} | {} |", d.name, e, row(&d.name, e).join(" | "));
            }
        }
        md.push('\n');
    };
    // `speed`: for a time-out of RBD+ITS the speed-up is still known to be at least
    // time-out / crb time.
    let ratio_vs = |d: &str, e: f64, crb: &str, f: &dyn Fn(&Record, &Record) -> f64, speed: bool| -> String {
        match (ok(res.get(d, crb, e)), res.get(d, RBD, e)) {
            (Some(c), Some(b)) if ok(Some(b)).is_some() => sig(f(c, b)),
            (Some(c), Some(b)) => match b.status {
                Status::TimedOut { limit_s, .. } if speed => format!("> {}", sig(limit_s / c.encode_s.unwrap_or(f64::NAN))),
                _ => "–".into(),
            },
            _ => "–".into(),
        }
    };
    let has = |m: &str| res.methods.iter().any(|x| x == m);
    let crbs: Vec<&str> = [CRB_PAPER, CRB_DEFAULT].into_iter().filter(|m| has(m)).collect();

    // Table 1.
    let _ = writeln!(md, "### Table 1: mean error (mm)\n");
    let mut head: Vec<String> = lossy.iter().map(|m| m.to_string()).collect();
    head.extend(crbs.iter().map(|c| format!("ratio {c} / RBD+ITS")));
    rows(&mut md, &head, &|d, e| {
        let mut v: Vec<String> = lossy.iter().map(|m| cell(res.get(d, m, e), |r| num(r.errors_mm.as_ref().map(|x| x.stats.mean_error), 2))).collect();
        for c in &crbs {
            v.push(ratio_vs(d, e, c, &|a, b| a.errors_mm.as_ref().unwrap().stats.mean_error / b.errors_mm.as_ref().unwrap().stats.mean_error, false));
        }
        v
    });
    let _ = writeln!(md, "Maximum error (mm), checked against ε on every node-frame (⚠ marks a violation):\n");
    rows(&mut md, &lossy.iter().map(|m| m.to_string()).collect::<Vec<_>>(), &|d, e| {
        lossy.iter().map(|m| cell(res.get(d, m, e), |r| num(r.errors_mm.as_ref().map(|x| x.stats.max_error), 2))).collect()
    });

    // Table 2.
    let _ = writeln!(md, "### Table 2: compression factor and encode time\n");
    let _ = writeln!(md, "Compression factor = frames × nodes × 12 / compressed bytes. Lossless: {}.\n", lossless.iter().map(|m| {
        let per: Vec<String> = res.datasets.iter().map(|d| format!("{} {}", d.name, cell(res.get(&d.name, m, 0.0), |r| num(r.compression_factor, 2)))).collect();
        format!("{m} ({})", per.join(", "))
    }).collect::<Vec<_>>().join("; "));
    let mut head: Vec<String> = lossy.iter().map(|m| m.to_string()).collect();
    head.extend(crbs.iter().map(|c| format!("{c} / RBD+ITS factor")));
    rows(&mut md, &head, &|d, e| {
        let mut v: Vec<String> = lossy.iter().map(|m| cell(res.get(d, m, e), |r| num(r.compression_factor, 1))).collect();
        for c in &crbs {
            v.push(ratio_vs(d, e, c, &|a, b| a.compression_factor.unwrap() / b.compression_factor.unwrap(), false));
        }
        v
    });
    // The generic codec against the datasets README's reference figures (full data only).
    let mut refs = Vec::new();
    for d in res.datasets.iter().filter(|d| d.frames == d.full_frames && d.nodes == d.full_nodes) {
        let Some((_, cf)) = GENERIC_REFERENCE.iter().find(|(n, _)| *n == d.name) else { continue };
        for (k, &e) in GENERIC_REFERENCE_EPS_MM.iter().enumerate() {
            if let Some(r) = ok(res.get(&d.name, "generic+zstd19", e)) {
                let m = r.compression_factor.unwrap();
                refs.push(format!("| {} | {e} | {m:.1} | {:.1} | {:+.0}% |", d.name, cf[k], 100.0 * (m / cf[k] - 1.0)));
            }
        }
    }
    if !refs.is_empty() {
        let _ = writeln!(md, "generic+zstd19 against the reference figures of `shared/datasets/README.md` (same recipe; the byte layout of the varint stream is this bench's, see `bench/README.md`):\n");
        let _ = writeln!(md, "| dataset | ε (mm) | measured | reference | difference |\n| --- | --- | --- | --- | --- |\n{}\n", refs.join("\n"));
    }
    let _ = writeln!(md, "Encode time (s), and how many times faster crb is than RBD+ITS in this run (\"> x\": RBD+ITS timed out, so x is a lower bound):\n");
    let mut head: Vec<String> = lossy.iter().map(|m| m.to_string()).collect();
    head.extend(crbs.iter().map(|c| format!("RBD+ITS time / {c} time")));
    rows(&mut md, &head, &|d, e| {
        let mut v: Vec<String> = lossy.iter().map(|m| cell(res.get(d, m, e), |r| num(r.encode_s, 2))).collect();
        for c in &crbs {
            v.push(ratio_vs(d, e, c, &|a, b| b.encode_s.unwrap() / a.encode_s.unwrap(), true));
        }
        v
    });
    let _ = writeln!(md, "Encode speed (node-frames per second):\n");
    rows(&mut md, &lossy.iter().map(|m| m.to_string()).collect::<Vec<_>>(), &|d, e| {
        lossy.iter().map(|m| cell(res.get(d, m, e), |r| rate(r.encode_node_frames_per_s))).collect()
    });
    // Averages over the cases where both ran, the paper's "3.3× smaller, 7–143× faster".
    for c in &crbs {
        let (mut sizes, mut speeds) = (Vec::new(), Vec::new());
        for d in &res.datasets {
            for &e in &res.eps_mm {
                if let (Some(a), Some(b)) = (ok(res.get(&d.name, c, e)), ok(res.get(&d.name, RBD, e))) {
                    sizes.push(a.compression_factor.unwrap() / b.compression_factor.unwrap());
                    speeds.push(b.encode_s.unwrap() / a.encode_s.unwrap());
                }
            }
        }
        if !sizes.is_empty() {
            let mean = sizes.iter().sum::<f64>() / sizes.len() as f64;
            let (lo, hi) = speeds.iter().fold((f64::INFINITY, 0f64), |(l, h), &s| (l.min(s), h.max(s)));
            let _ = writeln!(
                md,
                "- {c} vs RBD+ITS where both finished ({} cases): compression factor on average {:.2}× that of RBD+ITS; encode {}× to {}× as fast (paper: 3.3× the factor, 7–143× as fast).",
                sizes.len(),
                mean,
                sig(lo),
                sig(hi)
            );
        } else {
            let _ = writeln!(md, "- {c} vs RBD+ITS: no case where both finished.");
        }
    }
    md.push('\n');

    // Table 3.
    if !crbs.is_empty() {
        let _ = writeln!(md, "### Table 3: seconds per crb stage\n");
        let mut stages: Vec<String> = Vec::new();
        for r in res.records.iter().filter(|r| crbs.contains(&r.method.as_str())) {
            for (s, _) in &r.info.stage_seconds {
                if !stages.contains(s) {
                    stages.push(s.clone());
                }
            }
        }
        let pretty: Vec<String> = stages.iter().map(|s| s.replace('_', " ").replace("srb", "SRB").replace("crb", "CRB").replace("un ", "UN ")).collect();
        let _ = writeln!(md, "| dataset | ε (mm) | profile | {} | total encode | RBs | CRBs | UNs |", pretty.join(" | "));
        let _ = writeln!(md, "| --- | --- | --- |{} --- | --- | --- | --- |", " --- |".repeat(stages.len()));
        for d in &res.datasets {
            for &e in &res.eps_mm {
                for c in &crbs {
                    let Some(r) = ok(res.get(&d.name, c, e)) else { continue };
                    let st: Vec<String> = stages.iter().map(|s| r.info.stage_seconds.iter().find(|x| &x.0 == s).map(|x| format!("{:.3}", x.1)).unwrap_or("–".into())).collect();
                    let n = |v: Option<usize>| v.map(|v| v.to_string()).unwrap_or("–".into());
                    let _ = writeln!(md, "| {} | {} | {} | {} | {} | {} | {} | {} |", d.name, e, c.trim_start_matches("crb "), st.join(" | "), num(r.encode_s, 3), n(r.info.rbs), n(r.info.crbs), n(r.info.uns));
                }
            }
        }
        md.push('\n');
    }

    // Decode.
    let _ = writeln!(md, "### Decode time, all frames (s) and node-frames per second\n");
    let all: Vec<String> = res.methods.clone();
    rows(&mut md, &all, &|d, e| {
        all.iter().map(|m| cell(res.get(d, m, e), |r| format!("{} ({}/s)", num(r.decode_s, 3), rate(r.decode_node_frames_per_s)))).collect()
    });

    // Structure found by the rigid-body methods.
    let _ = writeln!(md, "### Structure found\n");
    let structural: Vec<&String> = res.methods.iter().filter(|m| m.contains("RBD") || m.starts_with("crb") || m.starts_with("TC")).collect();
    rows(&mut md, &structural.iter().map(|m| m.to_string()).collect::<Vec<_>>(), &|d, e| {
        structural.iter().map(|m| cell(res.get(d, m, e), |r| {
            let i = &r.info;
            let mut p = Vec::new();
            if let Some(v) = i.clusters { p.push(format!("{v} clusters")); }
            if let Some(v) = i.rbs { p.push(format!("{v} RBs")); }
            if let Some(v) = i.crbs { p.push(format!("{v} CRBs")); }
            if let Some(v) = i.uns { p.push(if r.method == RBD { format!("{v} nodes left to ITS") } else { format!("{v} UNs") }); }
            p.join(", ")
        })).collect()
    });

    // Figures.
    let _ = writeln!(md, "### Figure 14: live CRBs per frame against the number of RBs\n");
    for d in &res.datasets {
        let _ = writeln!(md, "![{} live CRBs per frame]({fig_rel}/{fig_prefix}fig14-{}.svg)\n", d.name, d.name);
    }
    let _ = writeln!(md, "### Figure 12: histogram of node errors (all node-frames)\n");
    for d in &res.datasets {
        let _ = writeln!(md, "![{} node-error histogram]({fig_rel}/{fig_prefix}fig12-{}.svg)\n", d.name, d.name);
    }
    for r in res.records.iter() {
        if let Status::Failed { message } = &r.status {
            let _ = writeln!(md, "- {} on {} at ε = {:?} mm failed: {}", r.method, r.dataset, r.eps_mm, message.replace('|', "/"));
        }
    }
    md
}

/// The SVG figures of a run: `(file name, contents)`.
pub fn figures(res: &Results, fig_prefix: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for d in &res.datasets {
        let mut series = Vec::new();
        for (k, &e) in res.eps_mm.iter().enumerate() {
            let color = EPS_COLORS[k % EPS_COLORS.len()];
            if let Some(r) = ok(res.get(&d.name, CRB_PAPER, e)).or_else(|| ok(res.get(&d.name, CRB_DEFAULT, e))) {
                if !r.info.live_crbs_per_frame.is_empty() {
                    series.push(Series {
                        name: format!("{}: live CRBs, {e} mm", r.method),
                        color,
                        dashed: true,
                        points: r.info.live_crbs_per_frame.iter().enumerate().map(|(f, &n)| (f as f64, f64::from(n))).collect(),
                    });
                }
            }
            let rb = ok(res.get(&d.name, RBD, e)).and_then(|r| r.info.rbs);
            if let Some(n) = rb {
                series.push(Series { name: format!("RBD+ITS: RBs, {e} mm"), color, dashed: false, points: vec![(0.0, n as f64), ((d.frames.max(2) - 1) as f64, n as f64)] });
            }
        }
        let title = format!("{}: CRBs per frame vs RBs (dashed: crb, solid: RBD+ITS)", d.name);
        out.push((format!("{fig_prefix}fig14-{}.svg", d.name), line_chart(&title, "frame", "count", &series)));

        let e = res.eps_mm.first().copied().unwrap_or(10.0);
        let colors = ["#d0342c", "#1f5fbf", "#2a9d3a", "#e67e22", "#8e44ad"];
        let mut bars = Vec::new();
        for (k, m) in [RBD, CRB_PAPER, CRB_DEFAULT, "ITS"].iter().enumerate() {
            if let Some(r) = ok(res.get(&d.name, m, e)) {
                let h = &r.errors_mm.as_ref().unwrap().histogram;
                let total: u64 = h.iter().sum::<u64>().max(1);
                bars.push(Bars { name: m.to_string(), color: colors[k], values: h.iter().map(|&c| 100.0 * c as f64 / total as f64).collect() });
            }
        }
        let labels: Vec<String> = (0..HISTOGRAM_BINS).map(|i| sig(e * i as f64 / HISTOGRAM_BINS as f64)).collect();
        let title = format!("{}: node errors at ε = {e} mm", d.name);
        out.push((format!("{fig_prefix}fig12-{}.svg", d.name), bar_chart(&title, "error (mm, bin start)", "% of node-frames", &labels, &bars)));
    }
    out
}

/// Replaces the text between `<!-- TAG:begin -->` and `<!-- TAG:end -->` in `doc` with
/// `body`, or appends a marked section when the markers are missing.
pub fn splice(doc: &str, tag: &str, body: &str) -> String {
    let (b, e) = (format!("<!-- {tag}:begin -->"), format!("<!-- {tag}:end -->"));
    match (doc.find(&b), doc.find(&e)) {
        (Some(i), Some(j)) if j > i => format!("{}{b}\n{body}{}", &doc[..i], &doc[j..]),
        _ => {
            let title = if tag == "bench" { "## Results" } else { "## Quick-mode results (cut-down data)" };
            let sep = if doc.is_empty() || doc.ends_with("\n\n") { "" } else if doc.ends_with('\n') { "\n" } else { "\n\n" };
            format!("{doc}{sep}{title}\n\n{b}\n{body}{e}\n")
        }
    }
}

/// The hand-written head of a new `BENCHMARKS.md`.
pub const INTRO: &str = "# Benchmarks\n\nMeasured by `cargo run --release -p crb-bench` (see `bench/README.md`). The sections \
between the markers are generated by the run; text outside them is kept.\n\n";

/// Writes the JSON, the figures and the Markdown section.
pub fn write(res: &Results, meta: &Meta, out: &Output) -> Result<()> {
    let prefix = if out.tag == "bench" { "" } else { "quick-" };
    std::fs::create_dir_all(&out.figures).with_context(|| format!("creating {}", out.figures.display()))?;
    if let Some(p) = out.json.parent() {
        std::fs::create_dir_all(p)?;
    }
    std::fs::write(&out.json, serde_json::to_string_pretty(&JsonOut { meta, results: res })?).with_context(|| format!("writing {}", out.json.display()))?;
    for (name, svg) in figures(res, prefix) {
        std::fs::write(out.figures.join(&name), svg)?;
    }
    let md_dir = out.markdown.parent().unwrap_or(Path::new("."));
    let fig_rel = relative(&out.figures, md_dir);
    let body = markdown(res, meta, &fig_rel, prefix);
    let doc = std::fs::read_to_string(&out.markdown).unwrap_or_else(|_| INTRO.to_string());
    std::fs::write(&out.markdown, splice(&doc, out.tag, &body)).with_context(|| format!("writing {}", out.markdown.display()))?;
    Ok(())
}

/// `path` relative to `base` when it lies below it, else `path` as is ("/"-separated).
fn relative(path: &Path, base: &Path) -> String {
    let p = path.strip_prefix(base).unwrap_or(path);
    p.components().map(|c| c.as_os_str().to_string_lossy()).collect::<Vec<_>>().join("/")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splice_keeps_hand_written_text() {
        let doc = "# B\n\nintro\n\n<!-- bench:begin -->\nold\n<!-- bench:end -->\n\nafter\n";
        let s = splice(doc, "bench", "new\n");
        assert_eq!(s, "# B\n\nintro\n\n<!-- bench:begin -->\nnew\n<!-- bench:end -->\n\nafter\n");
        let s2 = splice(&s, "bench-quick", "q\n");
        assert!(s2.starts_with(&s) && s2.contains("<!-- bench-quick:begin -->\nq\n<!-- bench-quick:end -->"));
        assert_eq!(splice(&s2, "bench-quick", "r\n").matches("bench-quick:begin").count(), 1);
    }

    #[test]
    fn date_is_plausible() {
        let d = utc_now();
        assert!(d.starts_with("20") && d.ends_with("UTC") && d.len() == 20, "{d}");
    }
}
