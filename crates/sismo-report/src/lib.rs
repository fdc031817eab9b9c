//! # sismo-report
//!
//! What Sismo shows a person: figures drawn once as SVG, their text set in the
//! embedded DejaVu Sans and turned into outlines, and rendered to PNG from the same
//! outlines ([`figures`]: Bode plots, time histories, spectra); and the pieces of an
//! HTML report ([`html`]: the header of what was run, tables, numbered figures with
//! captions, links to every file). Every function takes the data to draw and a
//! path; none runs a procedure.

pub mod figures;
pub mod html;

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
