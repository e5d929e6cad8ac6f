//! `crb-bench`: every method on every dataset at every ε, written to `BENCHMARKS.md`,
//! `bench/results.json` and `bench/figures/`. See `bench/README.md`.

use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::Parser;
use crb_bench::report::{self, Meta, Output};
use crb_bench::run::{self, Config, RBD_TIMEOUT_QUICK_S, RBD_TIMEOUT_S};

/// Benchmark crb against zlib, a generic error-bounded codec, ITS, TC+ITS and RBD+ITS.
#[derive(Parser, Debug)]
#[command(name = "crb-bench", version)]
struct Args {
    /// Extra `.npy` scenes (float32 [frames, nodes, 3], metres) to run besides the datasets.
    scenes: Vec<PathBuf>,
    /// Cut every dataset down (first 40 frames, every 8th node): a run of under 2 minutes.
    #[arg(long)]
    quick: bool,
    /// Folder of dataset folders (each with a positions.npy) [default: ../shared/datasets
    /// relative to the repository root].
    #[arg(long)]
    datasets: Option<PathBuf>,
    /// Skip the dataset folder; run only the scenes given on the command line.
    #[arg(long)]
    no_datasets: bool,
    /// Error bounds in millimetres.
    #[arg(long, value_delimiter = ',', default_values_t = vec![10.0, 50.0, 100.0])]
    eps_mm: Vec<f64>,
    /// Scene units per millimetre (0.001: scenes in metres).
    #[arg(long, default_value_t = 0.001)]
    units_per_mm: f64,
    /// Time-out of one RBD+ITS encode, seconds [default: 75, --quick: 8].
    #[arg(long)]
    rbd_timeout: Option<f64>,
    /// Run only these methods (repeatable; names as in the tables, e.g. "RBD+ITS").
    #[arg(long)]
    only: Vec<String>,
    /// Repository root: where BENCHMARKS.md and bench/ are written [default: this crate's
    /// parent folder].
    #[arg(long)]
    root: Option<PathBuf>,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let root = args.root.clone().unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(".."));
    let root = root.canonicalize().unwrap_or(root);
    let mut paths = Vec::new();
    if !args.no_datasets {
        let dir = args.datasets.clone().unwrap_or_else(|| root.join("..").join("shared").join("datasets"));
        paths.extend(run::discover(&dir)?);
    }
    paths.extend(args.scenes.iter().cloned());
    if paths.is_empty() {
        bail!("no datasets found and no scenes given");
    }
    let cfg = Config {
        eps_mm: args.eps_mm.clone(),
        units_per_mm: args.units_per_mm,
        quick: args.quick,
        rbd_timeout_s: args.rbd_timeout.unwrap_or(if args.quick { RBD_TIMEOUT_QUICK_S } else { RBD_TIMEOUT_S }),
        only: args.only.clone(),
        progress: true,
    };
    let mut datasets = Vec::new();
    for p in &paths {
        eprintln!("loading {}", p.display());
        datasets.push(run::load(p, cfg.quick)?);
    }
    let results = run::run(&datasets, &cfg);
    let out = Output::standard(&root, cfg.quick);
    report::write(&results, &Meta::collect(&root), &out)?;
    eprintln!("wrote {}, {} and {}/", out.markdown.display(), out.json.display(), out.figures.display());
    Ok(())
}
