//! crb encoder library.
#![deny(missing_docs)]

pub mod scene;
