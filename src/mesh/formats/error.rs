//! Why a mesh file cannot be read, by kind of failure. Every message is one line naming the
//! format and, where known, the line, element or part at fault, but not the file:
//! [`super::read_mesh`] adds that when it wraps the error into [`crate::Error::Input`].

use std::fmt::Display;

/// A mesh file this program cannot read; the `String`s are the complete messages.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MeshFormatError {
    /// The content is none of the formats listed in [`super::MeshFormat`].
    #[error("not a mesh file this program reads (OBJ, STL, PLY, OFF, 3MF)")]
    UnknownFormat,
    /// The file ends before what its header or its structure announces.
    #[error("{0}")]
    Truncated(String),
    /// A header, a line or an element does not have the shape the format prescribes.
    #[error("{0}")]
    Malformed(String),
    /// The file uses a variant of its format this program does not read (binary OFF,
    /// 4-dimensional OFF, homogeneous OBJ weights, an unknown 3MF unit, …).
    #[error("{0}")]
    Unsupported(String),
    /// A number (coordinate, count, index) cannot be read.
    #[error("{0}")]
    BadNumber(String),
    /// A face has fewer than 3 corners or refers to a vertex that does not exist.
    #[error("{0}")]
    BadFace(String),
    /// The 3MF zip archive, one of its parts or its XML cannot be read, or a part it needs
    /// is missing.
    #[error("{0}")]
    Archive(String),
}

impl MeshFormatError {
    /// The same failure with `context` (format, line, element) put before the message as
    /// `context: message`. [`MeshFormatError::UnknownFormat`] concerns the whole file and
    /// takes no context.
    pub(crate) fn context(self, context: impl Display) -> Self {
        let with = |message: String| format!("{context}: {message}");
        match self {
            MeshFormatError::UnknownFormat => MeshFormatError::UnknownFormat,
            MeshFormatError::Truncated(m) => MeshFormatError::Truncated(with(m)),
            MeshFormatError::Malformed(m) => MeshFormatError::Malformed(with(m)),
            MeshFormatError::Unsupported(m) => MeshFormatError::Unsupported(with(m)),
            MeshFormatError::BadNumber(m) => MeshFormatError::BadNumber(with(m)),
            MeshFormatError::BadFace(m) => MeshFormatError::BadFace(with(m)),
            MeshFormatError::Archive(m) => MeshFormatError::Archive(with(m)),
        }
    }
}
