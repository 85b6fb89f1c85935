//! PointNet weights in plain arrays, with BatchNorm folding for inference.

use super::{InvalidModel, PointNetConfig};

/// BatchNorm parameters and running statistics of one layer.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchNorm {
    /// Scale γ.
    pub gamma: Vec<f32>,
    /// Shift β.
    pub beta: Vec<f32>,
    /// Running mean.
    pub mean: Vec<f32>,
    /// Running variance.
    pub var: Vec<f32>,
}

/// One shared per-point layer: `y = ReLU(BN(W·x + b))`.
#[derive(Debug, Clone, PartialEq)]
pub struct Layer {
    /// `out × in`, row-major (PyTorch's conv1x1 weight without its trailing 1).
    pub weight: Vec<f32>,
    /// `out`.
    pub bias: Vec<f32>,
    /// The BatchNorm after the affine map (absent in a BN-free model).
    pub bn: Option<BatchNorm>,
}

/// A complete PointNet: its config and one [`Layer`] per pair of widths.
#[derive(Debug, Clone, PartialEq)]
pub struct PointNetWeights {
    /// The architecture.
    pub config: PointNetConfig,
    /// The layers, input first.
    pub layers: Vec<Layer>,
}

impl PointNetWeights {
    /// Checks that every array has the size the config implies and every value is finite.
    pub fn validate(&self) -> Result<(), InvalidModel> {
        self.config.validate()?;
        let w = &self.config.widths;
        if self.layers.len() != w.len() - 1 {
            return Err(InvalidModel(format!(
                "{} layers for widths {w:?}",
                self.layers.len()
            )));
        }
        for (i, l) in self.layers.iter().enumerate() {
            let (cin, cout) = (w[i], w[i + 1]);
            let bad = |what: &str, n: usize, want: usize| {
                format!("layer {}: {what} has {n} values, expected {want}", i + 1)
            };
            if l.weight.len() != cin * cout {
                return Err(InvalidModel(bad("the weight", l.weight.len(), cin * cout)));
            }
            if l.bias.len() != cout {
                return Err(InvalidModel(bad("the bias", l.bias.len(), cout)));
            }
            let mut all: Vec<&[f32]> = vec![&l.weight, &l.bias];
            if let Some(bn) = &l.bn {
                for (name, v) in [
                    ("gamma", &bn.gamma),
                    ("beta", &bn.beta),
                    ("running mean", &bn.mean),
                    ("running var", &bn.var),
                ] {
                    if v.len() != cout {
                        return Err(InvalidModel(bad(name, v.len(), cout)));
                    }
                    all.push(v);
                }
                if bn.var.iter().any(|&v| v < 0.0) {
                    return Err(InvalidModel(format!(
                        "layer {}: a negative running variance",
                        i + 1
                    )));
                }
            }
            if all.iter().any(|v| v.iter().any(|x| !x.is_finite())) {
                return Err(InvalidModel(format!(
                    "layer {}: a NaN or infinite parameter",
                    i + 1
                )));
            }
        }
        Ok(())
    }

    /// Random weights (He-style initialisation, identity BatchNorm), for tests and as a
    /// starting point for training.
    pub fn random(config: PointNetConfig, seed: u64) -> Self {
        use rand::Rng;
        let mut r = pnlk_geom::rng(seed);
        let layers = config
            .widths
            .windows(2)
            .map(|w| {
                let s = (2.0 / w[0] as f32).sqrt();
                Layer {
                    weight: (0..w[0] * w[1])
                        .map(|_| (r.random::<f32>() * 2.0 - 1.0) * s)
                        .collect(),
                    bias: (0..w[1]).map(|_| (r.random::<f32>() - 0.5) * 0.1).collect(),
                    bn: Some(BatchNorm {
                        gamma: vec![1.0; w[1]],
                        beta: vec![0.0; w[1]],
                        mean: vec![0.0; w[1]],
                        var: vec![1.0; w[1]],
                    }),
                }
            })
            .collect();
        Self { config, layers }
    }

    /// The layers with BatchNorm (in eval mode, running statistics) folded into the affine
    /// map: `(W', b')` with `W' = diag(s)·W`, `b' = s·(b − μ) + β`, `s = γ / √(σ² + ε)`.
    /// Computed in `f64`.
    pub fn folded(&self) -> Vec<(Vec<f32>, Vec<f32>)> {
        let eps = self.config.bn_eps;
        self.layers
            .iter()
            .map(|l| {
                let cout = l.bias.len();
                let cin = l.weight.len() / cout.max(1);
                match &l.bn {
                    None => (l.weight.clone(), l.bias.clone()),
                    Some(bn) => {
                        let s: Vec<f64> = (0..cout)
                            .map(|o| bn.gamma[o] as f64 / (bn.var[o] as f64 + eps).sqrt())
                            .collect();
                        let w = (0..cout * cin)
                            .map(|i| (l.weight[i] as f64 * s[i / cin]) as f32)
                            .collect();
                        let b = (0..cout)
                            .map(|o| {
                                (s[o] * (l.bias[o] as f64 - bn.mean[o] as f64) + bn.beta[o] as f64)
                                    as f32
                            })
                            .collect();
                        (w, b)
                    }
                }
            })
            .collect()
    }
}

/// The transpose of a `rows × cols` row-major matrix (weights `out × in` ↔ `in × out`).
pub fn transpose(m: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    let mut t = vec![0f32; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            t[c * rows + r] = m[r * cols + c];
        }
    }
    t
}
