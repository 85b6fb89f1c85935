//! pnlk: learned, correspondence-free rigid registration (PointNetLK) and its baselines.
//!
//! The data path, one module a stage: files ([`pnlk_io`]) → clouds ([`pnlk_geom`]) →
//! features ([`model`]) → Lucas–Kanade ([`lk`]) → transform ([`register`]) → reports
//! ([`report`]). [`icp`] is the classical baseline, [`pairs`] makes pairs with ground truth,
//! [`checkpoint`] reads and writes model files.

pub mod bench;
pub mod builtin;
pub mod checkpoint;
pub mod data;
pub mod demo;
pub mod eval;
pub mod icp;
pub mod lk;
pub mod model;
pub mod pairs;
pub mod plot;
pub mod register;
pub mod render;
pub mod report;

pub use pnlk_geom as geom;
pub use pnlk_io as io;
