//! Which tensor names hold which PointNet layer, for every checkpoint layout pnlk reads.
//!
//! - pnlk: `layers.{i}.weight|bias`, `layers.{i}.bn.weight|bias|running_mean|running_var`.
//! - learning3d: `feature_model.conv{n}.weight|bias`, `feature_model.bn{n}.*`.
//! - the original PointNetLK (`ptlk`): `ptnet.h1.{0,3}` / `ptnet.h2.{0,3,6}` convs, each followed
//!   by its BatchNorm at index + 1.
//! - PointNetLK Revisited: `ptnet.mlp{n}.0` convs (or linears) and `ptnet.mlp{n}.1` BatchNorms.
//!
//! A prefix such as `module.` (DataParallel) or `model.` is ignored.

use super::{CheckpointError, Tensor};
use crate::model::{BatchNorm, Layer, PointNetConfig, PointNetWeights};
use std::collections::BTreeMap;

/// The layout a checkpoint was recognised as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// pnlk's own.
    Pnlk,
    /// learning3d's PointNetLK.
    Learning3d,
    /// The original PointNetLK code.
    Ptlk,
    /// PointNetLK Revisited.
    Revisited,
}

impl Layout {
    /// A readable name.
    pub fn name(self) -> &'static str {
        match self {
            Layout::Pnlk => "pnlk",
            Layout::Learning3d => "learning3d",
            Layout::Ptlk => "PointNetLK (ptlk)",
            Layout::Revisited => "PointNetLK Revisited",
        }
    }
}

/// (conv prefix, BatchNorm prefix) of each layer, input first, for a layout.
fn layer_names(layout: Layout, names: &[String]) -> Vec<(String, String)> {
    let has = |n: &str| names.iter().any(|x| x == n);
    let mut out = Vec::new();
    match layout {
        Layout::Pnlk => {
            let mut i = 0;
            while has(&format!("layers.{i}.weight")) {
                out.push((format!("layers.{i}"), format!("layers.{i}.bn")));
                i += 1;
            }
        }
        Layout::Learning3d => {
            let mut i = 1;
            while has(&format!("feature_model.conv{i}.weight")) {
                out.push((
                    format!("feature_model.conv{i}"),
                    format!("feature_model.bn{i}"),
                ));
                i += 1;
            }
        }
        Layout::Ptlk => {
            for block in ["h1", "h2"] {
                let mut j = 0;
                while has(&format!("ptnet.{block}.{j}.weight")) {
                    out.push((
                        format!("ptnet.{block}.{j}"),
                        format!("ptnet.{block}.{}", j + 1),
                    ));
                    j += 3;
                }
            }
        }
        Layout::Revisited => {
            let mut i = 1;
            while has(&format!("ptnet.mlp{i}.0.weight")) {
                out.push((format!("ptnet.mlp{i}.0"), format!("ptnet.mlp{i}.1")));
                i += 1;
            }
        }
    }
    out
}

/// Recognises the layout and builds the weights. `pooling` and the BN epsilon come from the
/// caller (reference checkpoints do not store them); pnlk's own files carry their config.
pub fn weights_from_tensors(
    tensors: &BTreeMap<String, Tensor>,
    config: Option<PointNetConfig>,
    base: &PointNetConfig,
) -> Result<(PointNetWeights, Layout), CheckpointError> {
    // Strip a common wrapper prefix.
    let strip = |n: &str| -> String {
        for p in ["module.", "model."] {
            if let Some(r) = n.strip_prefix(p) {
                return r.to_string();
            }
        }
        n.to_string()
    };
    let t: BTreeMap<String, &Tensor> = tensors.iter().map(|(k, v)| (strip(k), v)).collect();
    let names: Vec<String> = t.keys().cloned().collect();
    let layout = [
        Layout::Pnlk,
        Layout::Learning3d,
        Layout::Ptlk,
        Layout::Revisited,
    ]
    .into_iter()
    .find(|&l| !layer_names(l, &names).is_empty())
    .ok_or_else(|| {
        let some: Vec<&str> = names.iter().take(6).map(String::as_str).collect();
        CheckpointError::Format(format!(
            "no PointNet layers recognised among the tensors (first names: {some:?})"
        ))
    })?;
    let get = |n: &str| t.get(n).copied();
    let mut layers = Vec::new();
    let mut widths = vec![3usize];
    for (conv, bn) in layer_names(layout, &names) {
        let w = get(&format!("{conv}.weight"))
            .ok_or_else(|| CheckpointError::Format(format!("{conv}.weight is missing")))?;
        // conv1x1 weights are [out, in, 1]; linear weights [out, in].
        let (cout, cin) = match w.shape.as_slice() {
            [o, i] | [o, i, 1] => (*o, *i),
            s => {
                return Err(CheckpointError::Format(format!(
                    "{conv}.weight has shape {s:?}, expected [out, in, 1] or [out, in]"
                )));
            }
        };
        if cin != *widths.last().unwrap_or(&0) {
            return Err(CheckpointError::Format(format!(
                "{conv}.weight takes {cin} inputs, the previous layer gives {}",
                widths.last().unwrap_or(&0)
            )));
        }
        let vector = |n: String| -> Result<Vec<f32>, CheckpointError> {
            let v = get(&n).ok_or_else(|| CheckpointError::Format(format!("{n} is missing")))?;
            if v.data.len() != cout {
                return Err(CheckpointError::Format(format!(
                    "{n} has {} values, expected {cout}",
                    v.data.len()
                )));
            }
            Ok(v.data.clone())
        };
        let bias = match get(&format!("{conv}.bias")) {
            Some(_) => vector(format!("{conv}.bias"))?,
            None => vec![0.0; cout],
        };
        let bn = if get(&format!("{bn}.running_mean")).is_some() {
            Some(BatchNorm {
                gamma: vector(format!("{bn}.weight"))?,
                beta: vector(format!("{bn}.bias"))?,
                mean: vector(format!("{bn}.running_mean"))?,
                var: vector(format!("{bn}.running_var"))?,
            })
        } else {
            None
        };
        layers.push(Layer {
            weight: w.data.clone(),
            bias,
            bn,
        });
        widths.push(cout);
    }
    let config = match config {
        Some(c) => {
            if c.widths != widths {
                return Err(CheckpointError::Format(format!(
                    "the config says widths {:?}, the tensors {widths:?}",
                    c.widths
                )));
            }
            c
        }
        None => PointNetConfig {
            widths,
            ..base.clone()
        },
    };
    let w = PointNetWeights { config, layers };
    w.validate().map_err(|e| CheckpointError::Format(e.0))?;
    Ok((w, layout))
}

/// The tensors of pnlk's own layout.
pub fn tensors_from_weights(w: &PointNetWeights) -> BTreeMap<String, Tensor> {
    let mut t = BTreeMap::new();
    for (i, l) in w.layers.iter().enumerate() {
        let (cout, cin) = (w.config.widths[i + 1], w.config.widths[i]);
        t.insert(
            format!("layers.{i}.weight"),
            Tensor::f32(vec![cout, cin], l.weight.clone()),
        );
        t.insert(
            format!("layers.{i}.bias"),
            Tensor::f32(vec![cout], l.bias.clone()),
        );
        if let Some(bn) = &l.bn {
            for (n, v) in [
                ("weight", &bn.gamma),
                ("bias", &bn.beta),
                ("running_mean", &bn.mean),
                ("running_var", &bn.var),
            ] {
                t.insert(
                    format!("layers.{i}.bn.{n}"),
                    Tensor::f32(vec![cout], v.clone()),
                );
            }
        }
    }
    t
}
