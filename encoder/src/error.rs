//! [`EncodeError`]: every way [`crate::encode`] and its helpers fail, grouped by who is at
//! fault, so a caller (the command line, a service, a binding) can map each to its own answer
//! without parsing messages.

use crate::input::InputError;

/// Why an encode failed. Messages are lower case, complete on their own, and name the frame and
/// node where that applies; the caller adds the file name it knows.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EncodeError {
    /// The caller's fault: an input file could not be read or is malformed (from
    /// [`crate::input::load`]).
    #[error(transparent)]
    Input(#[from] InputError),
    /// The caller's fault: the scene handed to the encoder is unusable — empty, non-finite
    /// positions, more nodes or frames than the format holds, a bad frame rate.
    #[error("{0}")]
    InvalidScene(String),
    /// The caller's fault: an option is out of range — ε, block frames, units, thread count,
    /// leaf size, grid.
    #[error("{0}")]
    InvalidOptions(String),
    /// The caller's choice of ε cannot be kept: the scene's coordinates are stored as float32,
    /// and near `max_abs` float32 cannot resolve `eps` (or the quantisation grids would need
    /// more bits than the format has). Retry with at least `min_eps`.
    #[error("error bound {eps:e} is too small for this scene: {reason}; the smallest bound it allows is about {min_eps:.3e}")]
    EpsilonTooSmall {
        /// The bound asked for, scene units.
        eps: f64,
        /// The smallest bound this scene allows (rounded up), scene units.
        min_eps: f64,
        /// Why, in words, with the magnitudes involved.
        reason: String,
    },
    /// The environment: `--backend gpu` was asked for but no adapter is available (no driver, or
    /// a build without the `gpu` feature). `auto` never returns this; it falls back to the CPU.
    #[error("{0}")]
    NoGpuAdapter(String),
    /// The environment: the GPU failed while encoding (device lost, read-back failed, the scene
    /// exceeds its limits). Retrying on the CPU backend is expected to work.
    #[error("{0}")]
    Gpu(String),
    /// A bug in crb: the encoder's own check of its output failed (the file it wrote does not
    /// parse, or decodes to a position over ε). Nothing was returned; please report it.
    #[error("internal error: {0}")]
    Verification(String),
}

#[cfg(feature = "gpu")]
impl From<crate::gpu::device::GpuError> for EncodeError {
    fn from(e: crate::gpu::device::GpuError) -> EncodeError {
        use crate::gpu::device::GpuError;
        match e {
            // Both happen while opening the device: there is no usable adapter.
            GpuError::NoAdapter { .. } | GpuError::Device(_) => EncodeError::NoGpuAdapter(e.to_string()),
            _ => EncodeError::Gpu(e.to_string()),
        }
    }
}

/// Short for results of the encoder library.
pub type Result<T, E = EncodeError> = std::result::Result<T, E>;
