//! The decoder's error type: what went wrong, grouped by who is at fault.

use std::fmt;

/// An error from reading a `.crb` file. Opaque: match on [`Error::kind`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Error {
    kind: ErrorKind,
}

/// What went wrong. Messages are lower case and cite the spec section that was broken.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The file is not a `.crb` file at all (SPEC §2).
    #[error("not a .crb file (bad signature)")]
    BadSignature,
    /// The file is a `.crb` file of a major version this decoder does not read (SPEC §2).
    #[error("unsupported .crb version {major}.{minor} (this decoder reads {}.x)", crate::format::VERSION_MAJOR)]
    UnsupportedVersion {
        /// Major version found.
        major: u16,
        /// Minor version found.
        minor: u16,
    },
    /// The data ends before the structure it announced (named by the payload).
    #[error("truncated file: {0}")]
    Truncated(String),
    /// Bytes follow the `END_` section (SPEC §3).
    #[error("trailing bytes after the END_ section ({0} bytes)")]
    TrailingBytes(usize),
    /// A section's CRC-32 does not match its contents (SPEC §3).
    #[error("corrupt section {section}: CRC-32 mismatch")]
    Checksum {
        /// Section type.
        section: String,
    },
    /// A field holds a value the spec does not allow (the payload says which, citing the spec).
    #[error("malformed file: {0}")]
    Malformed(String),
    /// Decoding would need more memory than the [`crate::Limits`] allow.
    #[error("file needs {needed} bytes of memory, over the limit of {limit} bytes")]
    LimitExceeded {
        /// Bytes the file asks for in total so far.
        needed: u64,
        /// The budget.
        limit: u64,
    },
    /// The caller asked for something out of range (a frame past the end, a short buffer).
    #[error("bad request: {0}")]
    BadRequest(String),
}

impl ErrorKind {
    /// The variant's name in kebab case (`"truncated"`, `"unsupported-version"`): what crosses
    /// the WebAssembly boundary as the JavaScript error's `kind`, so the viewer sorts errors
    /// without reading their messages (`CrbDecoderErrorKind` in web-viewer/src/crb-decoder.d.ts).
    pub fn code(&self) -> &'static str {
        match self {
            ErrorKind::BadSignature => "bad-signature",
            ErrorKind::UnsupportedVersion { .. } => "unsupported-version",
            ErrorKind::Truncated(_) => "truncated",
            ErrorKind::TrailingBytes(_) => "trailing-bytes",
            ErrorKind::Checksum { .. } => "checksum",
            ErrorKind::Malformed(_) => "malformed",
            ErrorKind::LimitExceeded { .. } => "limit-exceeded",
            ErrorKind::BadRequest(_) => "bad-request",
        }
    }
}

impl Error {
    /// What went wrong.
    pub fn kind(&self) -> &ErrorKind {
        &self.kind
    }

    pub(crate) fn malformed(msg: impl Into<String>) -> Error {
        ErrorKind::Malformed(msg.into()).into()
    }

    pub(crate) fn truncated(msg: impl Into<String>) -> Error {
        ErrorKind::Truncated(msg.into()).into()
    }

    pub(crate) fn bad_request(msg: impl Into<String>) -> Error {
        ErrorKind::BadRequest(msg.into()).into()
    }
}

impl From<ErrorKind> for Error {
    fn from(kind: ErrorKind) -> Error {
        Error { kind }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.kind.fmt(f)
    }
}

impl std::error::Error for Error {}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, Error>;
