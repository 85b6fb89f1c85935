//! Errors that name the file, the place in it and what is wrong.

use std::path::{Path, PathBuf};

/// Where in a file a problem is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Location {
    /// A line number (1-based) of a text file or header.
    Line(usize),
    /// A byte offset of a binary file.
    Byte(usize),
    /// The file as a whole.
    None,
}

impl std::fmt::Display for Location {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Location::Line(l) => write!(f, "line {l}: "),
            Location::Byte(b) => write!(f, "byte {b}: "),
            Location::None => Ok(()),
        }
    }
}

/// A problem in a file's content, without the file's name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{at}{message}")]
pub struct ReadError {
    /// Where it is.
    pub at: Location,
    /// What is wrong.
    pub message: String,
}

impl ReadError {
    /// A problem at a place.
    pub fn new(at: Location, message: impl Into<String>) -> Self {
        Self {
            at,
            message: message.into(),
        }
    }
}

/// An error reading or writing a file.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The file could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The content is malformed.
    #[error("{} ({format}): {source}", path.display())]
    Read {
        path: PathBuf,
        format: &'static str,
        source: ReadError,
    },
    /// Neither the extension nor the content says what the file is.
    #[error("{}: unknown file format (expected .ply, .pcd, .off, .obj, .stl, .xyz/.csv/.txt or .npy)", path.display())]
    UnknownFormat { path: PathBuf },
    /// A mesh was needed, but the file has no faces.
    #[error("{}: the file has no faces, but a mesh is needed", path.display())]
    NoFaces { path: PathBuf },
    /// A value cannot be written (for example a cloud that is empty).
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
}

impl Error {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn read(path: &Path, format: crate::Format, source: ReadError) -> Self {
        Error::Read {
            path: path.to_path_buf(),
            format: format.name(),
            source,
        }
    }

    pub(crate) fn invalid(path: &Path, message: impl Into<String>) -> Self {
        Error::Invalid {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}
