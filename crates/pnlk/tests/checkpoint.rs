//! Model files: pnlk's own format, the reference layouts (learning3d, original, Revisited) and
//! malformed files, all made by the tests.

use pnlk::checkpoint::safetensors;
use pnlk::checkpoint::{
    CheckpointError, Layout, Tensor, load_model, model_bytes, parse_model, save_model,
};
use pnlk::model::{PointNetConfig, PointNetWeights, Pooling};
use std::collections::BTreeMap;

fn random(widths: Vec<usize>) -> PointNetWeights {
    PointNetWeights::random(
        PointNetConfig {
            widths,
            ..PointNetConfig::default()
        },
        3,
    )
}

/// The tensors of `w` under another layout's names (conv weights as `[out, in, 1]`).
fn renamed(
    w: &PointNetWeights,
    conv: impl Fn(usize) -> String,
    bn: impl Fn(usize) -> String,
) -> BTreeMap<String, Tensor> {
    let mut t = BTreeMap::new();
    for (i, l) in w.layers.iter().enumerate() {
        let (cout, cin) = (w.config.widths[i + 1], w.config.widths[i]);
        t.insert(
            format!("{}.weight", conv(i)),
            Tensor::f32(vec![cout, cin, 1], l.weight.clone()),
        );
        t.insert(
            format!("{}.bias", conv(i)),
            Tensor::f32(vec![cout], l.bias.clone()),
        );
        let b = l.bn.as_ref().unwrap();
        for (n, v) in [
            ("weight", &b.gamma),
            ("bias", &b.beta),
            ("running_mean", &b.mean),
            ("running_var", &b.var),
        ] {
            t.insert(format!("{}.{n}", bn(i)), Tensor::f32(vec![cout], v.clone()));
        }
        t.insert(
            format!("{}.num_batches_tracked", bn(i)),
            Tensor::f32(vec![], vec![100.0]),
        );
    }
    t.insert("dt".into(), Tensor::f32(vec![1, 6], vec![0.01; 6]));
    t
}

#[test]
fn every_reference_layout_is_recognised() {
    let w = random(vec![3, 64, 128, 256]);
    let base = PointNetConfig {
        pooling: Pooling::Avg,
        ..PointNetConfig::default()
    };
    let cases: Vec<(Layout, BTreeMap<String, Tensor>)> = vec![
        (
            Layout::Learning3d,
            renamed(
                &w,
                |i| format!("feature_model.conv{}", i + 1),
                |i| format!("feature_model.bn{}", i + 1),
            ),
        ),
        (
            Layout::Revisited,
            renamed(
                &w,
                |i| format!("module.ptnet.mlp{}.0", i + 1),
                |i| format!("module.ptnet.mlp{}.1", i + 1),
            ),
        ),
    ];
    for (layout, t) in cases {
        let m = parse_model(&safetensors::write(&t, &BTreeMap::new()), &base).unwrap();
        assert_eq!(m.layout, layout);
        assert_eq!(m.weights.layers, w.layers, "{layout:?}");
        assert_eq!(
            m.weights.config.pooling,
            Pooling::Avg,
            "pooling comes from the caller"
        );
    }
    // The original code's h1/h2 blocks (5 layers: h1.0, h1.3, h2.0, h2.3, h2.6).
    let w5 = random(vec![3, 8, 8, 8, 16, 32]);
    let names = [
        "ptnet.h1.0",
        "ptnet.h1.3",
        "ptnet.h2.0",
        "ptnet.h2.3",
        "ptnet.h2.6",
    ];
    let t = renamed(
        &w5,
        |i| names[i].to_string(),
        |i| {
            let (b, j) = names[i].rsplit_once('.').unwrap();
            format!("{b}.{}", j.parse::<usize>().unwrap() + 1)
        },
    );
    let m = parse_model(&safetensors::write(&t, &BTreeMap::new()), &base).unwrap();
    assert_eq!((m.layout, &m.weights.layers), (Layout::Ptlk, &w5.layers));
}

#[test]
fn own_format_saves_atomically_and_carries_its_config() {
    let dir = tempfile::tempdir().unwrap();
    let w = PointNetWeights::random(
        PointNetConfig {
            widths: vec![3, 16, 24],
            pooling: Pooling::Avg,
            bn_eps: 1e-3,
        },
        5,
    );
    let p = dir.path().join("m.safetensors");
    save_model(&p, &w).unwrap();
    let m = load_model(&p, &PointNetConfig::default()).unwrap();
    assert_eq!((m.layout, m.weights), (Layout::Pnlk, w.clone()));
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "no temporary file left"
    );
    let mut bad = w.clone();
    bad.layers[0].bias.pop();
    assert!(save_model(&dir.path().join("bad.safetensors"), &bad).is_err());
    assert!(!dir.path().join("bad.safetensors").exists());
}

#[test]
fn malformed_model_files_fail_cleanly() {
    let base = PointNetConfig::default();
    let w = random(vec![3, 8, 16]);
    let good = model_bytes(&w);
    let err = |b: &[u8]| match parse_model(b, &base) {
        Err(CheckpointError::Format(m)) => m,
        Err(e) => e.to_string(),
        Ok(_) => panic!("accepted a malformed model"),
    };
    for cut in [0, 5, 8, 20, good.len() / 2, good.len() - 1] {
        let m = err(&good[..cut]);
        assert!(!m.is_empty());
    }
    assert!(err(b"PK\x03\x04zip").contains("safetensors"));
    assert!(
        err(b"\x80\x02\x8a\x0a\x6c\xfc\x9c\x46\xf9\x20\x6a\xa8\x50\x19trailing").contains("pickle")
    );
    // Tensors that are not a PointNet.
    let mut t = BTreeMap::new();
    t.insert(
        "encoder.weight".to_string(),
        Tensor::f32(vec![2, 2], vec![0.0; 4]),
    );
    assert!(err(&safetensors::write(&t, &BTreeMap::new())).contains("no PointNet layers"));
    // A layer whose input does not match the previous output.
    let mut t = renamed(
        &w,
        |i| format!("feature_model.conv{}", i + 1),
        |i| format!("feature_model.bn{}", i + 1),
    );
    t.insert(
        "feature_model.conv2.weight".into(),
        Tensor::f32(vec![16, 9, 1], vec![0.0; 144]),
    );
    assert!(err(&safetensors::write(&t, &BTreeMap::new())).contains("inputs"));
    // NaN weights.
    let mut nan = w.clone();
    nan.layers[1].weight[3] = f32::NAN;
    assert!(err(&model_bytes(&nan)).contains("NaN"));
}
