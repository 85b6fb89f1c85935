//! PointNet in burn, for training and for any burn device (CPU `flex`, GPU `wgpu`), bound to
//! pnlk's fused inference path by parity tests. Training (the differentiable LK loop, the
//! classifier, data) builds on this crate.

pub mod classifier;
pub mod engine;
pub mod fused;
pub mod lk;
pub mod pointnet;
pub mod se3;
pub mod train;

pub use pointnet::{BurnFeatures, PointNet, PointNetModelConfig};
