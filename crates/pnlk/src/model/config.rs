//! What describes a PointNet: layer widths, pooling, BatchNorm epsilon.

use serde::{Deserialize, Serialize};
use strum::{Display, EnumString, VariantNames};

/// How per-point features become one global feature vector.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Serialize,
    Deserialize,
    Default,
    Display,
    EnumString,
    VariantNames,
)]
#[serde(rename_all = "lowercase")]
#[strum(serialize_all = "lowercase")]
pub enum Pooling {
    /// The maximum over points (the paper's default).
    #[default]
    Max,
    /// The mean over points (more robust to noise, per the paper).
    #[strum(to_string = "avg", serialize = "mean", serialize = "average")]
    Avg,
}

/// A PointNet without T-net: shared per-point layers `widths[0] → widths[1] → …`, each
/// conv1x1 + BatchNorm + ReLU, then pooling over points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointNetConfig {
    /// Layer widths, starting with the 3 input coordinates. Default 3-64-64-64-128-1024.
    pub widths: Vec<usize>,
    /// Max or average pooling.
    pub pooling: Pooling,
    /// BatchNorm's epsilon (PyTorch: 1e-5).
    pub bn_eps: f64,
}

impl Default for PointNetConfig {
    fn default() -> Self {
        Self {
            widths: vec![3, 64, 64, 64, 128, 1024],
            pooling: Pooling::Max,
            bn_eps: 1e-5,
        }
    }
}

impl PointNetConfig {
    /// The feature dimension K (the last width).
    pub fn dim(&self) -> usize {
        self.widths.last().copied().unwrap_or(0)
    }

    /// Multiply-adds per point of one forward pass.
    pub fn macs_per_point(&self) -> usize {
        self.widths.windows(2).map(|w| w[0] * w[1]).sum()
    }

    /// Checks the widths.
    pub fn validate(&self) -> Result<(), super::InvalidModel> {
        if self.widths.len() < 2 || self.widths[0] != 3 || self.widths.contains(&0) {
            return Err(super::InvalidModel(format!(
                "layer widths {:?} must start at 3 and have at least one layer",
                self.widths
            )));
        }
        if !(self.bn_eps > 0.0 && self.bn_eps.is_finite()) {
            return Err(super::InvalidModel(format!(
                "BatchNorm epsilon {} must be positive",
                self.bn_eps
            )));
        }
        Ok(())
    }
}
