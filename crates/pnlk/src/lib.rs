//! pnlk: learned, correspondence-free rigid registration (PointNetLK) and its baselines.
//!
//! The data path, one module a stage: files ([`pnlk_io`]) → clouds ([`pnlk_geom`]) →
//! features ([`model`]) → Lucas–Kanade ([`lk`]) → transform ([`register`]). [`icp`] is the
//! classical baseline and refinement, [`goicp`] the globally optimal one, [`fit`] the
//! geometric confidence of a result (and the check that keeps the start when a result is
//! worse), [`search`] the global start for orientations beyond the loop's basin, [`overlap`]
//! the stage for pairs that overlap in part, [`checkpoint`] reads and writes model files, [`builtin`]
//! is the model pnlk ships. [`align`] is the one call for the common case.
//!
//! The experiments (evaluations, demo, plots, reports) live in `pnlk-lab`, the data sets in
//! `pnlk-data`; this crate needs neither.

pub mod builtin;
pub mod checkpoint;
mod error;
pub mod fit;
pub mod goicp;
pub mod half_turn;
pub mod icp;
pub mod lk;
pub mod model;
pub mod overlap;
pub mod register;
pub mod scan;
pub mod search;

pub use error::Error;
pub use pnlk_geom as geom;
pub use pnlk_io as io;
pub use register::align;
