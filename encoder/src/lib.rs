//! # Brief overview
//!
//! `crb-encoder` compresses time-varying 3D data (mesh vertices or particles over time) by
//! composite rigid body construction (Ma et al. 2014): KD-tree leaves → small rigid bodies
//! built in parallel → SRB combination by disjoint union on a grid → UN compression 1 →
//! composite rigid bodies split over time → UN compression 2 → a `.crb` file, verified by
//! decoding it before it is returned. Every decoded position is within ε of the input.
//!
//! One module per stage, in pipeline order: [`kd_tree`], [`srb_construction`],
//! [`srb_combination`], [`un_compression1`], [`crb_generation`], [`un_compression2`],
//! [`un_prediction`], [`reference_coding`] and [`face_coding`] and [`file_writer`] (entropy
//! coding), [`verify`]; [`pipeline`] runs them. What they pass between each other (bodies, the
//! CRB tree, the plans of unassigned nodes) is in [`model`], below every stage; no module
//! imports one above it (`module_graph_tests`). [`request`] is what a user asks for, by name,
//! as the command line, the service and the Python package take it.
//! The heavy stages ask their error tests through a [`backend::Backend`]: the CPU (rayon), or
//! with feature `gpu` (on by default) wgpu compute kernels in `gpu`, whose binary32 answers
//! are only filters that the CPU confirms with the decoder's arithmetic.
//!
//! # Example
//!
//! ```no_run
//! use crb_encoder::{encode, EncodeOptions, input};
//! let scene = input::load("scene.npy".as_ref(), &input::InputOptions::default()).unwrap();
//! let out = encode(&scene, &EncodeOptions { eps: 0.01, ..Default::default() }).unwrap();
//! crb_encoder::atomic_file::write("scene.crb".as_ref(), &out.bytes).unwrap();
//! ```
#![deny(missing_docs)]

pub mod atomic_file;
pub mod backend;
pub mod context;
pub mod crb_generation;
pub mod error;
pub mod error_eval;
pub mod face_coding;
pub mod file_writer;
pub mod gltf_export;
pub mod gltf_meshopt;
mod heap;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod input;
pub mod kd_tree;
mod mapped;
pub mod model;
pub mod output;
pub mod pipeline;
pub mod procedural;
pub mod reference_coding;
pub mod request;
pub mod rigid_fit;
pub mod scene;
pub mod spatial_hash;
pub mod srb_combination;
pub mod srb_construction;
pub mod un_compression1;
pub mod un_compression2;
pub mod un_prediction;
pub mod verify;

#[cfg(test)]
mod module_graph_tests;
#[cfg(test)]
mod stage_tests;

pub use crb_decoder::Profile;
pub use backend::BackendChoice;
pub use error::EncodeError;
pub use pipeline::{encode, encode_with, Decomposition, EncodeOptions, EncodeReport, Encoded, UnassignedCost};
pub use request::{EncodeRequest, RequestError, Spelling};
pub use scene::Scene;
