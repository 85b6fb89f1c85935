//! pnlk: learned, correspondence-free rigid registration (PointNetLK) and its baselines.
//!
//! The data path, one module a stage: files ([`pnlk_io`]) → clouds ([`pnlk_geom`]) →
//! registration pairs ([`pairs`]) → registration ([`icp`]) → reports ([`report`]).
//! The PointNet model and the Lucas–Kanade loop join this crate with the engine.

pub mod demo;
pub mod icp;
pub mod pairs;
pub mod report;

pub use pnlk_geom as geom;
pub use pnlk_io as io;
