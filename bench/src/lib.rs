//! Benchmark suite for crb: the paper's Tables 1–3 and Figures 12 and 14, measured in one run
//! against the baselines the paper compares with.
//!
//! # Brief overview
//!
//! Every method is a real codec behind the [`methods::Method`] trait: `encode` turns a
//! [`Scene`](crb_encoder::scene::Scene) into bytes within an error bound ε, `decode` turns the
//! bytes back into positions. The runner ([`run`]) encodes, decodes every frame, measures the
//! error of every node at every frame against the input ([`measure`]), times both directions
//! and collects the figures; [`report`] writes `bench/results.json`, the generated sections of
//! `BENCHMARKS.md` and the SVG pictures ([`svg`]).
//!
//! Methods (one file each under `methods/`):
//! - `zlib`: flate2 on the raw float32 bytes (lossless);
//! - `generic`: uniform quantisation (step 2ε/√3), per-node first- or second-order temporal
//!   delta, zigzag varints, then zstd level 19 or deflate level 9;
//! - `its`: Rosen & Popescu's individual trajectory simplification;
//! - `tc_its`: greedy trajectory clustering, then ITS on the cluster representatives;
//! - `rbd_its`: Rosen & Popescu's rigid body decomposition with the global serial search, ITS
//!   for the nodes left over, bounded by a documented time-out;
//! - `crb`: this project's encoder, `--profile paper` and default.
//!
//! # Example
//!
//! ```no_run
//! use crb_bench::methods::{its::Its, Method, Shape};
//! # fn scene() -> crb_encoder::scene::Scene { unimplemented!() }
//! let scene = scene();
//! let m = Its;
//! let enc = m.encode(&scene, 0.01, &crb_bench::methods::Budget::unlimited()).unwrap();
//! let dec = m.decode(&enc.bytes, Shape::of(&scene)).unwrap();
//! let err = crb_bench::measure::measure(&scene, &dec, 0.01);
//! assert!(err.stats.max_error <= 0.01);
//! ```
#![deny(missing_docs)]

pub mod bytes;
pub mod measure;
pub mod methods;
pub mod report;
pub mod rigid;
pub mod run;
pub mod svg;
pub mod synthetic;
