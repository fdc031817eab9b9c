//! # sismo-report
//!
//! What Sismo shows a person: figures drawn once as SVG, their text set in the
//! embedded DejaVu Sans and turned into outlines, and rendered to PNG from the same
//! outlines ([`figures`]: Bode plots, time histories, spectra); and the pieces of an
//! HTML report ([`html`]: the header of what was run, tables, numbered figures with
//! captions, links to every file). Every function takes the data to draw and a
//! path; none runs a procedure.

pub mod experiment;
pub mod figures;
pub mod html;
pub mod iterate;
pub mod study;

/// A figure that could not be drawn or written.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// The drawing failed (an empty range, a backend error).
    #[error("{0}")]
    Draw(String),
    /// Writing the figure's file failed.
    #[error("writing {path}: {message}")]
    Write {
        /// The file.
        path: String,
        /// What the system said.
        message: String,
    },
}

/// A report that could not be made: a figure, a document, or the data behind it.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A figure could not be drawn or written.
    #[error(transparent)]
    Figure(#[from] FigureError),
    /// Writing a document failed, or the library refused.
    #[error(transparent)]
    Lab(#[from] sismo_lab::LabError),
    /// A model computation for a figure failed.
    #[error(transparent)]
    Core(#[from] sismo_core::Error),
    /// A document could not be serialised.
    #[error("serialising a document: {0}")]
    Json(#[from] serde_json::Error),
}

impl ReportError {
    /// True when the user can fix it (a folder that cannot be written, a refusal).
    pub fn is_user_error(&self) -> bool {
        match self {
            ReportError::Lab(e) => e.is_user_error(),
            ReportError::Core(e) => e.is_user_error(),
            ReportError::Figure(_) | ReportError::Json(_) => false,
        }
    }
}
