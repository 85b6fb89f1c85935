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
        let m = parse_model(&safetensors::write(&t, &BTreeMap::new()).unwrap(), &base).unwrap();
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
    let m = parse_model(&safetensors::write(&t, &BTreeMap::new()).unwrap(), &base).unwrap();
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
    let good = model_bytes(&w).unwrap();
    let err = |b: &[u8]| match parse_model(b, &base) {
        Err(CheckpointError::Format(m)) => m,
        Err(e) => e.to_string(),
        Ok(_) => panic!("accepted a malformed model"),
    };
    for cut in [0, 5, 8, 20, good.len() / 2, good.len() - 1] {
        let m = err(&good[..cut]);
        assert!(!m.is_empty());
    }
    assert!(err(b"PK\x03\x04zip").contains("PyTorch zip checkpoint"));
    assert!(
        err(b"\x80\x02\x8a\x0a\x6c\xfc\x9c\x46\xf9\x20\x6a\xa8\x50\x19trailing").contains("pickle")
    );
    // Tensors that are not a PointNet.
    let mut t = BTreeMap::new();
    t.insert(
        "encoder.weight".to_string(),
        Tensor::f32(vec![2, 2], vec![0.0; 4]),
    );
    assert!(err(&safetensors::write(&t, &BTreeMap::new()).unwrap()).contains("no PointNet layers"));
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
    assert!(err(&safetensors::write(&t, &BTreeMap::new()).unwrap()).contains("inputs"));
    // NaN weights.
    let mut nan = w.clone();
    nan.layers[1].weight[3] = f32::NAN;
    assert!(err(&model_bytes(&nan).unwrap()).contains("NaN"));
}

/// A protocol-2 pickle of `{"epoch": 3, "model": OrderedDict(name → tensor)}` as `torch.save`
/// writes it, each tensor `_rebuild_tensor_v2` of a float storage given by a persistent id
/// `('storage', torch.FloatStorage, key, 'cpu', numel)`; the storages are keys `0`, `1`, ….
fn torch_pickle(tensors: &BTreeMap<String, Tensor>) -> Vec<u8> {
    fn text(p: &mut Vec<u8>, s: &str) {
        p.push(b'X');
        p.extend_from_slice(&(s.len() as u32).to_le_bytes());
        p.extend_from_slice(s.as_bytes());
    }
    fn int(p: &mut Vec<u8>, v: usize) {
        p.push(b'J');
        p.extend_from_slice(&(v as i32).to_le_bytes());
    }
    fn ints(p: &mut Vec<u8>, v: &[usize]) {
        p.push(b'(');
        for &x in v {
            int(p, x);
        }
        p.push(b't');
    }
    let mut p = b"\x80\x02}(".to_vec(); // PROTO 2, EMPTY_DICT, MARK
    text(&mut p, "epoch");
    int(&mut p, 3);
    text(&mut p, "model");
    p.extend_from_slice(b"ccollections\nOrderedDict\n)R("); // OrderedDict(), MARK
    for (key, (name, t)) in tensors.iter().enumerate() {
        text(&mut p, name);
        p.extend_from_slice(b"ctorch._utils\n_rebuild_tensor_v2\n(("); // GLOBAL, MARK, MARK
        text(&mut p, "storage");
        p.extend_from_slice(b"ctorch\nFloatStorage\n");
        text(&mut p, &key.to_string());
        text(&mut p, "cpu");
        int(&mut p, t.data.len());
        p.extend_from_slice(b"tQ"); // TUPLE, BINPERSID
        int(&mut p, 0);
        ints(&mut p, &t.shape);
        let mut stride = vec![1usize; t.shape.len()];
        for d in (0..t.shape.len().saturating_sub(1)).rev() {
            stride[d] = stride[d + 1] * t.shape[d + 1];
        }
        ints(&mut p, &stride);
        p.extend_from_slice(b"\x89ccollections\nOrderedDict\n)RtR"); // False, hooks, TUPLE, REDUCE
    }
    p.extend_from_slice(b"uu."); // SETITEMS (model), SETITEMS (root), STOP
    p
}

/// The zip archive of `torch.save` (PyTorch ≥ 1.6): `archive/data.pkl`, `archive/byteorder`,
/// `archive/data/<key>` per storage, all stored uncompressed.
fn torch_zip(tensors: &BTreeMap<String, Tensor>) -> Vec<u8> {
    use std::io::Write;
    let mut z = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let stored =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    z.start_file("archive/data.pkl", stored).unwrap();
    z.write_all(&torch_pickle(tensors)).unwrap();
    z.start_file("archive/byteorder", stored).unwrap();
    z.write_all(b"little").unwrap();
    for (key, t) in tensors.values().enumerate() {
        z.start_file(format!("archive/data/{key}"), stored).unwrap();
        for v in &t.data {
            z.write_all(&v.to_le_bytes()).unwrap();
        }
    }
    z.start_file("archive/version", stored).unwrap();
    z.write_all(b"3\n").unwrap();
    z.finish().unwrap().into_inner()
}

#[test]
fn a_zip_pytorch_checkpoint_is_read_without_executing_anything() {
    let w = random(vec![3, 64, 128, 256]);
    let t = renamed(
        &w,
        |i| format!("feature_model.conv{}", i + 1),
        |i| format!("feature_model.bn{}", i + 1),
    );
    let bytes = torch_zip(&t);
    let m = parse_model(&bytes, &PointNetConfig::default()).unwrap();
    assert_eq!((m.container, m.layout), ("torch-zip", Layout::Learning3d));
    assert_eq!(m.weights.layers, w.layers);
    // From a file too.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("best_model.pth");
    std::fs::write(&path, &bytes).unwrap();
    assert_eq!(
        load_model(&path, &PointNetConfig::default())
            .unwrap()
            .weights
            .layers,
        w.layers
    );
    // Truncated, a missing storage, big-endian storages: clear errors, no panic.
    for cut in [10, bytes.len() / 2, bytes.len() - 1] {
        let e = parse_model(&bytes[..cut], &PointNetConfig::default()).unwrap_err();
        assert!(e.to_string().contains("zip"), "{e}");
    }
    let mut z = zip::ZipArchive::new(std::io::Cursor::new(torch_zip(&t))).unwrap();
    let mut w2 = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    for i in 0..z.len() {
        let f = z.by_index_raw(i).unwrap();
        if f.name().unwrap() != "archive/data/3" {
            w2.raw_copy_file(f).unwrap();
        }
    }
    let missing = w2.finish().unwrap().into_inner();
    let e = parse_model(&missing, &PointNetConfig::default()).unwrap_err();
    assert!(e.to_string().contains("archive/data/3"), "{e}");
    let big = {
        let mut z = zip::ZipArchive::new(std::io::Cursor::new(bytes.clone())).unwrap();
        let mut w2 = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
        let stored = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Stored);
        for i in 0..z.len() {
            let f = z.by_index_raw(i).unwrap();
            if f.name().unwrap() == "archive/byteorder" {
                drop(f);
                w2.start_file("archive/byteorder", stored).unwrap();
                std::io::Write::write_all(&mut w2, b"big").unwrap();
            } else {
                w2.raw_copy_file(f).unwrap();
            }
        }
        w2.finish().unwrap().into_inner()
    };
    let e = parse_model(&big, &PointNetConfig::default()).unwrap_err();
    assert!(e.to_string().contains("byte order"), "{e}");
}

#[test]
fn every_dtype_decodes_to_its_f32_value() {
    let dec = |dtype: &str, bytes: &[u8], n: usize| {
        pnlk::checkpoint::Tensor::from_le_bytes(dtype, vec![n], bytes).map(|t| t.data)
    };
    // f16: 1, −2, the largest finite 65504, the smallest subnormal 2⁻²⁴.
    let f16 = [0x00, 0x3C, 0x00, 0xC0, 0xFF, 0x7B, 0x01, 0x00];
    assert_eq!(
        dec("F16", &f16, 4).unwrap(),
        vec![1.0, -2.0, 65504.0, 2f32.powi(-24)]
    );
    // bf16: 1 and −0.5.
    assert_eq!(
        dec("BF16", &[0x80, 0x3F, 0x00, 0xBF], 2).unwrap(),
        vec![1.0, -0.5]
    );
    assert_eq!(dec("F64", &0.25f64.to_le_bytes(), 1).unwrap(), vec![0.25]);
    assert_eq!(dec("I64", &(-7i64).to_le_bytes(), 1).unwrap(), vec![-7.0]);
    assert_eq!(dec("I32", &3i32.to_le_bytes(), 1).unwrap(), vec![3.0]);
    let e = dec("F32", &[0; 6], 2).unwrap_err().to_string();
    assert!(e.contains("6 bytes") && e.contains("F32"), "{e}");
    assert!(dec("U8", &[0], 1).unwrap_err().to_string().contains("U8"));
    let huge = pnlk::checkpoint::Tensor::from_le_bytes("F32", vec![usize::MAX, 2], &[]);
    assert!(huge.unwrap_err().to_string().contains("overflows"));
}

#[test]
fn safetensors_files_round_trip_with_their_metadata_and_bad_ones_are_named() {
    let mut t = BTreeMap::new();
    t.insert(
        "a".to_string(),
        Tensor::f32(vec![2, 2], vec![1.0, -2.0, 3.5, 0.0]),
    );
    t.insert("b".to_string(), Tensor::f32(vec![1], vec![7.0]));
    let meta = BTreeMap::from([("k".to_string(), "v".to_string())]);
    let bytes = safetensors::write(&t, &meta).unwrap();
    assert!(safetensors::is_safetensors(&bytes));
    let (back, back_meta) = safetensors::read(&bytes).unwrap();
    assert_eq!((back, back_meta), (t, meta));
    // Truncated data and a header that claims more than the file holds are errors.
    for bad in [&bytes[..bytes.len() - 4], &bytes[..12]] {
        let e = safetensors::read(bad).unwrap_err().to_string();
        assert!(e.starts_with("safetensors: "), "{e}");
    }
}
