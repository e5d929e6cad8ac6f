//! The runner: every method on every dataset at every ε, timed and checked.
//!
//! In: datasets (scenes with names) and a [`Config`]. Out: [`Results`], one [`Record`] per
//! (dataset, method, ε); lossless methods run once per dataset (ε plays no part for them).
//! Progress goes to stderr: which dataset, which ε, which method, and each outcome.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use crb_encoder::scene::Scene;
use serde::Serialize;

use crate::measure::{measure, Errors};
use crate::methods::{self, Budget, Method, MethodInfo, Shape, TimedOut};

/// What to run and how.
#[derive(Clone, Debug)]
pub struct Config {
    /// Error bounds in millimetres.
    pub eps_mm: Vec<f64>,
    /// Scene units per millimetre (0.001 for scenes in metres, the shared datasets' unit).
    pub units_per_mm: f64,
    /// Cut every dataset down (see [`quick_subset`]).
    pub quick: bool,
    /// Time-out of one RBD+ITS encode, seconds.
    pub rbd_timeout_s: f64,
    /// Run only the methods with these names (all when empty).
    pub only: Vec<String>,
    /// Print progress to stderr.
    pub progress: bool,
}

/// RBD+ITS time-out of the full run, seconds: nine encodes (3 datasets × 3 ε) at most
/// 9 × 75 s ≈ 11 min, which keeps the whole run under the 20 minutes asked for.
pub const RBD_TIMEOUT_S: f64 = 75.0;
/// RBD+ITS time-out in `--quick` mode, seconds.
pub const RBD_TIMEOUT_QUICK_S: f64 = 8.0;
/// `--quick`: frames kept from the start of each dataset.
pub const QUICK_FRAMES: usize = 40;
/// `--quick`: every n-th node kept.
pub const QUICK_NODE_STEP: usize = 8;

impl Default for Config {
    fn default() -> Self {
        Config {
            eps_mm: vec![10.0, 50.0, 100.0],
            units_per_mm: 0.001,
            quick: false,
            rbd_timeout_s: RBD_TIMEOUT_S,
            only: Vec::new(),
            progress: true,
        }
    }
}

/// A named scene to benchmark.
pub struct Dataset {
    /// Folder or file name.
    pub name: String,
    /// Where it was read from (empty for synthetic scenes).
    pub path: String,
    /// The scene as measured (cut down in quick mode).
    pub scene: Scene,
    /// Frames × nodes before any cut.
    pub full_shape: (usize, usize),
}

/// How one encode ended.
#[derive(Clone, Debug, Serialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Status {
    /// Encoded, decoded, within the bound.
    Ok,
    /// Encoded and decoded, but some node-frame is off by more than ε (or a lossless method
    /// is not exact). The figures are kept and the tables flag it.
    BoundViolated,
    /// The encode ran past its time-out.
    TimedOut {
        /// The time-out, seconds.
        limit_s: f64,
        /// Fraction of the work done.
        progress: f64,
    },
    /// Encode or decode failed.
    Failed {
        /// The error.
        message: String,
    },
}

/// One (dataset, method, ε) measurement.
#[derive(Clone, Debug, Serialize)]
pub struct Record {
    /// Dataset name.
    pub dataset: String,
    /// Method name.
    pub method: String,
    /// ε in millimetres; `None` for lossless methods.
    pub eps_mm: Option<f64>,
    /// Outcome.
    pub status: Status,
    /// Compressed size.
    pub bytes: Option<u64>,
    /// frames × nodes × 12 / bytes.
    pub compression_factor: Option<f64>,
    /// Errors in millimetres (`max_error`, `mean_error`, `rms_error`; histogram over `[0, ε]`).
    pub errors_mm: Option<Errors>,
    /// Encode wall time, seconds (the time-out for a time-out).
    pub encode_s: Option<f64>,
    /// Decode wall time of all frames, seconds.
    pub decode_s: Option<f64>,
    /// Node-frames encoded per second.
    pub encode_node_frames_per_s: Option<f64>,
    /// Node-frames decoded per second.
    pub decode_node_frames_per_s: Option<f64>,
    /// Counts and stage timings reported by the method.
    pub info: MethodInfo,
}

/// Facts about one dataset as run.
#[derive(Clone, Debug, Serialize)]
pub struct DatasetInfo {
    /// Name.
    pub name: String,
    /// Source path.
    pub path: String,
    /// Frames measured.
    pub frames: usize,
    /// Nodes measured.
    pub nodes: usize,
    /// Frames × nodes of the full dataset.
    pub full_frames: usize,
    /// Nodes of the full dataset.
    pub full_nodes: usize,
    /// Bounding-box diagonal, scene units.
    pub diagonal: f64,
}

/// Everything one run measured.
#[derive(Clone, Debug, Serialize)]
pub struct Results {
    /// Quick mode?
    pub quick: bool,
    /// ε values, mm.
    pub eps_mm: Vec<f64>,
    /// RBD+ITS time-out, seconds.
    pub rbd_timeout_s: f64,
    /// Method names in table order.
    pub methods: Vec<String>,
    /// Datasets in run order.
    pub datasets: Vec<DatasetInfo>,
    /// All measurements.
    pub records: Vec<Record>,
    /// Wall time of the whole run, seconds.
    pub total_s: f64,
}

impl Results {
    /// The record of `method` on `dataset` at `eps_mm` (any ε for lossless methods).
    pub fn get(&self, dataset: &str, method: &str, eps_mm: f64) -> Option<&Record> {
        self.records
            .iter()
            .find(|r| r.dataset == dataset && r.method == method && r.eps_mm.is_none_or(|e| e == eps_mm))
    }
}

/// The cut-down scene of `--quick`: the first [`QUICK_FRAMES`] frames, every
/// [`QUICK_NODE_STEP`]-th node.
pub fn quick_subset(scene: &Scene) -> Scene {
    let nodes: Vec<usize> = (0..scene.nodes).step_by(QUICK_NODE_STEP).collect();
    scene.subset(0..scene.frames.min(QUICK_FRAMES), &nodes)
}

/// Dataset folders under `dir` that hold a `positions.npy`, sorted by name.
pub fn discover(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let entries = std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))?;
    for e in entries {
        let p = e?.path().join("positions.npy");
        if p.is_file() {
            out.push(p);
        }
    }
    out.sort();
    Ok(out)
}

/// Name of a dataset file: its folder for `…/NAME/positions.npy`, else the file stem.
pub fn dataset_name(path: &Path) -> String {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    match path.parent().and_then(|p| p.file_name()) {
        Some(dir) if stem == "positions" => dir.to_string_lossy().into_owned(),
        _ => stem,
    }
}

/// Reads a dataset through the encoder's input readers, cut down in quick mode.
pub fn load(path: &Path, quick: bool) -> Result<Dataset> {
    let scene = crb_encoder::input::load(path, &crb_encoder::input::InputOptions::default())
        .with_context(|| format!("loading {}", path.display()))?;
    Ok(Dataset::new(dataset_name(path), path.display().to_string(), scene, quick))
}

impl Dataset {
    /// A dataset from a scene, cut down when `quick`.
    pub fn new(name: String, path: String, scene: Scene, quick: bool) -> Dataset {
        let full_shape = (scene.frames, scene.nodes);
        let scene = if quick { quick_subset(&scene) } else { scene };
        Dataset { name, path, scene, full_shape }
    }
}

fn progress(cfg: &Config, msg: std::fmt::Arguments) {
    if cfg.progress {
        eprintln!("{msg}");
    }
}

/// What one finished encode and decode measured: bytes, encode and decode seconds, errors
/// (scene units) and the method's report.
pub type Measured = (u64, f64, f64, Errors, MethodInfo);

/// Encodes, decodes and measures one method on one scene.
pub fn measure_one(m: &dyn Method, scene: &Scene, eps: f64, budget: Budget) -> (Status, Option<Measured>) {
    let t0 = Instant::now();
    let enc = match m.encode(scene, eps, &budget) {
        Ok(e) => e,
        Err(e) => {
            return match e.downcast_ref::<TimedOut>() {
                Some(t) => (Status::TimedOut { limit_s: t.limit_s, progress: t.progress }, None),
                None => (Status::Failed { message: format!("encode: {e:#}") }, None),
            }
        }
    };
    let encode_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let dec = match m.decode(&enc.bytes, Shape::of(scene)) {
        Ok(d) => d,
        Err(e) => return (Status::Failed { message: format!("decode: {e:#}") }, None),
    };
    let decode_s = t1.elapsed().as_secs_f64();
    if dec.len() != scene.positions.len() {
        return (Status::Failed { message: format!("decode gave {} values, expected {}", dec.len(), scene.positions.len()) }, None);
    }
    let stats = measure(scene, &dec, eps);
    let ok = if m.lossless() { stats.inexact == 0 } else { stats.stats.max_error <= eps };
    let status = if ok { Status::Ok } else { Status::BoundViolated };
    (status, Some((enc.bytes.len() as u64, encode_s, decode_s, stats, enc.info)))
}

/// Runs every selected method on every dataset at every ε.
pub fn run(datasets: &[Dataset], cfg: &Config) -> Results {
    run_methods(datasets, cfg, &methods::all())
}

/// [`run`] with an explicit method list.
pub fn run_methods(datasets: &[Dataset], cfg: &Config, all: &[Box<dyn Method>]) -> Results {
    let t_run = Instant::now();
    let selected: Vec<&dyn Method> =
        all.iter().map(|m| m.as_ref()).filter(|m| cfg.only.is_empty() || cfg.only.iter().any(|o| o.eq_ignore_ascii_case(m.name()))).collect();
    let mut records = Vec::new();
    let mut infos = Vec::new();
    for (di, d) in datasets.iter().enumerate() {
        let s = &d.scene;
        infos.push(DatasetInfo {
            name: d.name.clone(),
            path: d.path.clone(),
            frames: s.frames,
            nodes: s.nodes,
            full_frames: d.full_shape.0,
            full_nodes: d.full_shape.1,
            diagonal: s.diagonal(),
        });
        let node_frames = (s.frames * s.nodes) as f64;
        for (ei, &eps_mm) in cfg.eps_mm.iter().enumerate() {
            for m in &selected {
                if m.lossless() && ei > 0 {
                    continue;
                }
                progress(cfg, format_args!(
                    "[{}/{}] {} ({} frames × {} nodes){}  {:<16} …",
                    di + 1,
                    datasets.len(),
                    d.name,
                    s.frames,
                    s.nodes,
                    if m.lossless() { String::new() } else { format!("  ε = {eps_mm} mm") },
                    m.name()
                ));
                let eps = eps_mm * cfg.units_per_mm;
                let budget = if m.name() == "RBD+ITS" { Budget::seconds(cfg.rbd_timeout_s) } else { Budget::unlimited() };
                let (status, out) = measure_one(*m, s, eps, budget);
                let mm = 1.0 / cfg.units_per_mm;
                let mut r = Record {
                    dataset: d.name.clone(),
                    method: m.name().to_string(),
                    eps_mm: (!m.lossless()).then_some(eps_mm),
                    status: status.clone(),
                    bytes: None,
                    compression_factor: None,
                    errors_mm: None,
                    encode_s: None,
                    decode_s: None,
                    encode_node_frames_per_s: None,
                    decode_node_frames_per_s: None,
                    info: MethodInfo::default(),
                };
                if let Status::TimedOut { limit_s, .. } = status {
                    r.encode_s = Some(limit_s);
                }
                if let Some((bytes, enc_s, dec_s, st, info)) = out {
                    r.bytes = Some(bytes);
                    r.compression_factor = Some(s.raw_bytes() as f64 / bytes.max(1) as f64);
                    r.errors_mm = Some(st.scaled(mm));
                    r.encode_s = Some(enc_s);
                    r.decode_s = Some(dec_s);
                    r.encode_node_frames_per_s = Some(node_frames / enc_s.max(1e-9));
                    r.decode_node_frames_per_s = Some(node_frames / dec_s.max(1e-9));
                    r.info = info;
                }
                progress(cfg, format_args!("      {}", outcome(&r)));
                records.push(r);
            }
        }
    }
    Results {
        quick: cfg.quick,
        eps_mm: cfg.eps_mm.clone(),
        rbd_timeout_s: cfg.rbd_timeout_s,
        methods: selected.iter().map(|m| m.name().to_string()).collect(),
        datasets: infos,
        records,
        total_s: t_run.elapsed().as_secs_f64(),
    }
}

/// One line about a record, for progress output.
pub fn outcome(r: &Record) -> String {
    match &r.status {
        Status::TimedOut { limit_s, progress } => format!("time-out after {limit_s:.0} s ({:.0}% of nodes visited)", progress * 100.0),
        Status::Failed { message } => format!("FAILED: {message}"),
        st => {
            let e = r.errors_mm.as_ref().unwrap();
            format!(
                "{}factor {:.2}, max {:.3} mm, mean {:.3} mm, encode {:.2} s, decode {:.3} s",
                if *st == Status::BoundViolated { "BOUND VIOLATED: " } else { "" },
                r.compression_factor.unwrap(),
                e.stats.max_error,
                e.stats.mean_error,
                r.encode_s.unwrap(),
                r.decode_s.unwrap()
            )
        }
    }
}
