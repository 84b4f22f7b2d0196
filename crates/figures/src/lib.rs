//! The figures (docs/figures.md): the paper's panels of a run (the road from above, every
//! stakeholder's score, the speed, the lateral deviation) and the heat maps and lines of a
//! sweep's outcomes over two swept keys.
//!
//! One drawing path: every figure is drawn once, as SVG, with plotters; its PNG is that SVG
//! rasterised by resvg ([`png_from_svg`]) with the font embedded in this crate (DejaVu Sans,
//! `fonts/LICENSE-DejaVu.txt`), never a system font, so the same figure gives the same PNG
//! bytes on any machine with the same build.
//!
//! The data come in as plain structs: [`Run`] is built from the public records
//! (`reasonable-format`'s views, or the JSON lines of a run's directory: the same values, so
//! the command line and the service draw the same figure), [`SweepTable`] from a sweep's
//! `runs.csv`. Nothing here does I/O: callers read files or the store and write the bytes.

mod data;
mod panels;
mod raster;
mod sweep;

pub use data::{Replan, RoadView, Run, RunBuilder, Scores};
pub use panels::{RunFigure, run_figure_svg};
pub use raster::{PNG_SCALE, png_from_svg};
pub use sweep::{
    DEFAULT_METRICS, SweepFigure, SweepFigureKind, SweepOptions, SweepTable, sweep_figures,
};

/// A figure that could not be drawn: bad data (a run with no step, an unknown column) or a
/// failure of the drawing backend.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct FigureError(pub String);

impl FigureError {
    pub fn new(message: impl Into<String>) -> Self {
        FigureError(message.into())
    }
}

/// Every figure's size in SVG pixels (user units) unless it says otherwise.
pub const SIZE: (u32, u32) = (900, 420);
