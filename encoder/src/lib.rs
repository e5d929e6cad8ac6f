//! crb encoder library.
#![deny(missing_docs)]

pub mod input;
pub mod output;
pub mod scene;
