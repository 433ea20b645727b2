//! The one error type of the core; the binding crate maps each variant to a Python exception.

use std::path::Path;

/// Everything that can go wrong in the core.
#[derive(Debug, thiserror::Error)]
pub enum VividexError {
    /// A file or directory is missing or unreadable.
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    /// A file exists but its content is wrong (malformed XML, bad mesh, wrong array shape...).
    #[error("{path}: {message}")]
    Format { path: String, message: String },
    /// A name that is not among the known ones.
    #[error("unknown {kind} '{name}'; known: {known}")]
    UnknownName { kind: String, name: String, known: String },
    /// A bad argument value (non-finite action, wrong length...).
    #[error("{0}")]
    Value(String),
}

/// Result alias of the core.
pub type Result<T> = std::result::Result<T, VividexError>;

impl VividexError {
    /// A missing or unreadable path.
    pub fn io(path: impl AsRef<Path>, message: String) -> Self {
        Self::Io { path: path.as_ref().display().to_string(), message }
    }
    /// A malformed file.
    pub fn format(path: impl AsRef<Path>, message: String) -> Self {
        Self::Format { path: path.as_ref().display().to_string(), message }
    }
    /// An unknown name among `known`.
    pub fn unknown(kind: &str, name: &str, known: &[&str]) -> Self {
        Self::UnknownName { kind: kind.into(), name: name.into(), known: known.join(", ") }
    }
}
