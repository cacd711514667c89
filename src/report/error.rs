//! What can go wrong reading runs into a report and writing or serving its pages; each names
//! the folder, file or port.

use std::path::{Path, PathBuf};

/// Errors of `report`.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// What was asked for cannot be done (a root that is not a folder).
    #[error("{0}")]
    Usage(String),
    /// A run folder or report folder someone gave us is not what it should be.
    #[error("{0}")]
    BadInput(String),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("copying {} to {}: {source}", from.display(), to.display())]
    Copy {
        from: PathBuf,
        to: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: reading the run: {source}", path.display())]
    Run {
        path: PathBuf,
        // Boxed: a TrainError is large, and every report result carries this variant's size.
        source: Box<crate::train::TrainError>,
    },
    #[error("listening on 127.0.0.1:{port}: {source}")]
    Listen { port: u16, source: std::io::Error },
    #[error(transparent)]
    Figure(#[from] crate::render::FigureError),
    #[error(transparent)]
    Write(#[from] crate::fsx::WriteError),
}

crate::error_kind!(ReportError);

impl ReportError {
    pub fn kind(&self) -> crate::ErrorKind {
        use crate::ErrorKind as K;
        match self {
            ReportError::Usage(_) => K::Usage,
            ReportError::BadInput(_) => K::BadInput,
            ReportError::Io { .. }
            | ReportError::Copy { .. }
            | ReportError::Listen { .. }
            | ReportError::Write(_) => K::Io,
            ReportError::Run { source, .. } => source.kind(),
            ReportError::Figure(e) => e.kind(),
        }
    }

    /// An I/O error on `path`.
    pub fn io(path: &Path) -> impl Fn(std::io::Error) -> ReportError + '_ {
        move |source| ReportError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
