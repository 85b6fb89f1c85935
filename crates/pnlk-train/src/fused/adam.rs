//! Adam (Kingma & Ba) over the parameters of an [`Mlp`], with its state saved for `--resume`.

use super::mlp::{Mlp, MlpGrads};
use pnlk::checkpoint::{CheckpointError, Tensor};
use std::collections::BTreeMap;

/// Adam's moments and step count.
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    m: MlpGrads,
    v: MlpGrads,
    t: u64,
    beta1: f64,
    beta2: f64,
    eps: f64,
}

impl Adam {
    /// Fresh state for `mlp` with PyTorch's defaults (β = 0.9, 0.999; ε = 1e-8).
    pub fn new(mlp: &Mlp) -> Self {
        Self {
            m: MlpGrads::zeros(mlp),
            v: MlpGrads::zeros(mlp),
            t: 0,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }

    /// One update of `mlp` with learning rate `lr`.
    pub fn step(&mut self, mlp: &mut Mlp, g: &MlpGrads, lr: f64) {
        self.t += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        let c1 = 1.0 - b1.powi(self.t as i32);
        let c2 = 1.0 - b2.powi(self.t as i32);
        let params = mlp.w.iter_mut().chain(mlp.b.iter_mut());
        let grads = g.w.iter().chain(&g.b);
        let ms = self.m.w.iter_mut().chain(self.m.b.iter_mut());
        let vs = self.v.w.iter_mut().chain(self.v.b.iter_mut());
        for (((p, g), m), v) in params.zip(grads).zip(ms).zip(vs) {
            for i in 0..p.len() {
                let gi = g[i] as f64;
                let mi = b1 * m[i] as f64 + (1.0 - b1) * gi;
                let vi = b2 * v[i] as f64 + (1.0 - b2) * gi * gi;
                m[i] = mi as f32;
                v[i] = vi as f32;
                let update = lr * (mi / c1) / ((vi / c2).sqrt() + self.eps);
                p[i] = (p[i] as f64 - update) as f32;
            }
        }
    }

    /// The state as safetensors bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>, CheckpointError> {
        let mut t = BTreeMap::new();
        for (name, g) in [("m", &self.m), ("v", &self.v)] {
            for (l, (w, b)) in g.w.iter().zip(&g.b).enumerate() {
                t.insert(
                    format!("{name}.{l}.w"),
                    Tensor::f32(vec![w.len()], w.clone()),
                );
                t.insert(
                    format!("{name}.{l}.b"),
                    Tensor::f32(vec![b.len()], b.clone()),
                );
            }
        }
        let meta = BTreeMap::from([("adam.t".to_string(), self.t.to_string())]);
        pnlk::checkpoint::safetensors::write(&t, &meta)
    }

    /// Reads a state written by [`Self::to_bytes`] for a model shaped like `mlp`.
    pub fn from_bytes(mlp: &Mlp, bytes: &[u8]) -> Result<Self, CheckpointError> {
        let bad = |m: String| CheckpointError::Format(m);
        let (tensors, metadata) = pnlk::checkpoint::safetensors::read(bytes)?;
        let mut s = Self::new(mlp);
        s.t = metadata
            .get("adam.t")
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| bad("the optimizer state has no step count".into()))?;
        for (name, g) in [("m", &mut s.m), ("v", &mut s.v)] {
            for l in 0..g.w.len() {
                for (suffix, dst) in [("w", &mut g.w[l]), ("b", &mut g.b[l])] {
                    let key = format!("{name}.{l}.{suffix}");
                    let src = tensors
                        .get(&key)
                        .ok_or_else(|| bad(format!("the optimizer state lacks {key}")))?;
                    if src.data.len() != dst.len() {
                        return Err(bad(format!(
                            "the optimizer state's {key} has the wrong size"
                        )));
                    }
                    dst.copy_from_slice(&src.data);
                }
            }
        }
        Ok(s)
    }
}
