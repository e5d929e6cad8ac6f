//! crb decoder.
#![deny(missing_docs)]

pub mod bytes;
pub mod container;
pub mod error;
pub mod format;
pub mod header;
pub mod limits;
pub mod transform;
