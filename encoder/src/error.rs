//! Placeholder until the typed-error work merges.
/// An encode error.
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    /// Options.
    #[error("{0}")]
    InvalidOptions(String),
    /// No adapter.
    #[error("{0}")]
    NoGpuAdapter(String),
    /// GPU failure.
    #[error("{0}")]
    Gpu(String),
    /// Verification.
    #[error("{0}")]
    Verification(String),
}
#[cfg(feature = "gpu")]
impl From<crate::gpu::device::GpuError> for EncodeError {
    fn from(e: crate::gpu::device::GpuError) -> EncodeError {
        EncodeError::Gpu(e.to_string())
    }
}
