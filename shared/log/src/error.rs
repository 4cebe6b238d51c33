//! Errors of log reading and writing.

use std::path::PathBuf;

use thiserror::Error;

/// Writing a log failed.
#[derive(Debug, Error)]
pub enum WriteError {
    /// The file could not be created.
    #[error("cannot create {path}: {source}")]
    Create {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Writing the file failed (disk full, I/O error).
    #[error("writing {path} failed: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The MCAP writer failed (disk full, I/O error).
    #[error("writing {path} failed: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The MCAP error.
        source: mcap::McapError,
    },
    /// A block's bytes do not have its size.
    #[error("a {block} sample has {got} bytes, expected {expected}")]
    BadLength {
        /// Block type.
        block: &'static str,
        /// Bytes given.
        got: usize,
        /// Bytes expected.
        expected: usize,
    },
}

/// Reading a log failed before any record could be read.
#[derive(Debug, Error)]
pub enum ReadError {
    /// The file could not be opened or read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
}
