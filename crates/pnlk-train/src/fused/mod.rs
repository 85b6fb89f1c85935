//! The fast CPU training engine: the LK loop on the fused kernels with a hand-written reverse
//! pass, Adam, and a data-dependent initialisation. BatchNorm is folded into the affine maps
//! (as at inference), so the parameters are the folded weights.

pub mod adam;
pub mod lk;
pub mod mlp;

pub use adam::Adam;
pub use lk::{StepConfig, StepError, StepOutput, TrainPair, lk_step};
pub use mlp::{Mlp, MlpGrads};
