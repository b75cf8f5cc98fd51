//! The library's one error type.
//!
//! Every variant carries the context a user needs to fix the input: the file,
//! and the line or element where it applies. Library code returns these and
//! never panics on user input.

use std::path::PathBuf;

/// Everything that can go wrong in Relief.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A text file (OBJ) is malformed at a given line.
    #[error("{path}:{line}: {message}")]
    Parse { path: PathBuf, line: usize, message: String },
    /// An image could not be decoded or holds unusable values.
    #[error("{path}: {message}")]
    Image { path: PathBuf, message: String },
    /// A mesh is unusable as it is (no faces, no UVs, a bad index...).
    #[error("{what}: {message}")]
    Mesh { what: String, message: String },
    /// An option is out of its range.
    #[error("invalid {name}: {message}")]
    Option { name: &'static str, message: String },
    /// Refinement would exceed the triangle cap.
    #[error(
        "refinement would make more than {limit} triangles (raise --max-triangles, \
         raise --tolerance or lower --max-level)"
    )]
    TooManyTriangles { limit: u64 },
}

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), source }
    }

    /// A mesh error about `what` (a file name or "mesh").
    pub fn mesh(what: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Mesh { what: what.into(), message: message.into() }
    }
}

/// The library's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
