//! PointNet in burn, for training and for any burn device (CPU `flex`, GPU `wgpu`), bound to
//! pnlk's fused inference path by parity tests. Training (the differentiable LK loop, the
//! classifier, data) builds on this crate.

pub mod classifier;
pub mod engine;
mod epoch;
pub mod fused;
pub mod lk;
pub mod pointnet;
pub mod progress;
pub mod run;
pub mod se3;
pub mod settings;
pub mod train;

pub use pointnet::{BurnFeatures, PointNet, PointNetModelConfig};

/// The burn device for training: `cpu` (burn's flex backend) or, in a build with the `wgpu`
/// feature, `wgpu` (the first GPU adapter wgpu finds), with autodiff.
pub fn training_device(name: &str) -> Result<burn::prelude::Device, run::TrainError> {
    use burn::prelude::Device;
    use run::TrainError::Settings;
    match name {
        "cpu" => Ok(Device::flex().autodiff()),
        #[cfg(feature = "wgpu")]
        "wgpu" => Ok(Device::wgpu(Default::default()).autodiff()),
        #[cfg(not(feature = "wgpu"))]
        "wgpu" => Err(Settings("this pnlk was built without the GPU backend: build it with `cargo build --release --features wgpu`".into())),
        other => Err(Settings(format!("unknown device {other:?} (expected cpu or wgpu)"))),
    }
}
