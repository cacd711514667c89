//! What can go wrong drawing a figure, writing a frame or rendering a dataset; each names the
//! file or the value.

use std::path::{Path, PathBuf};

/// Errors of `render`.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// An input a figure reads (a run's metrics) is not what it should be.
    #[error("{}: {what}", path.display())]
    BadInput { path: PathBuf, what: String },
    /// plotters or the PNG encoder failed.
    #[error("{}: drawing: {what}", path.display())]
    Draw { path: PathBuf, what: String },
    /// No usable font for the figure's text.
    #[error("{0}")]
    Font(String),
    /// A figure asked for in a way that cannot be drawn.
    #[error("{0}")]
    Usage(String),
    #[error(transparent)]
    Env(#[from] crate::envs::EnvError),
    #[error(transparent)]
    Sim(#[from] crate::sim::SimError),
    #[error(transparent)]
    Render(#[from] crate::sim::RenderError),
    #[error(transparent)]
    Video(#[from] super::video::VideoError),
    #[error(transparent)]
    Write(#[from] crate::fsx::WriteError),
}

crate::error_kind!(FigureError);

impl FigureError {
    pub fn kind(&self) -> crate::ErrorKind {
        use crate::ErrorKind as K;
        match self {
            FigureError::Io { .. } | FigureError::Write(_) | FigureError::Font(_) => K::Io,
            FigureError::BadInput { .. } => K::BadInput,
            FigureError::Draw { .. } => K::Internal,
            FigureError::Usage(_) => K::Usage,
            FigureError::Env(e) => e.kind(),
            FigureError::Sim(e) => e.kind(),
            FigureError::Render(e) => e.kind(),
            FigureError::Video(e) => e.kind(),
        }
    }

    /// The error of a drawing step on `path`.
    pub fn draw(path: &Path, what: impl std::fmt::Display) -> FigureError {
        FigureError::Draw {
            path: path.to_path_buf(),
            what: what.to_string(),
        }
    }

    /// An I/O error on `path`.
    pub fn io(path: &Path) -> impl Fn(std::io::Error) -> FigureError + '_ {
        move |source| FigureError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
