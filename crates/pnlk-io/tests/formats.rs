//! Every reader on files the tests write themselves: each format and variant, and malformed
//! input that must fail with a message naming the place.

use pnlk_geom::{PointCloud, Se3, Twist};
use pnlk_io::transform::{
    RowFormat, parse_rows, parse_transform, read_transform, write_rows, write_transform,
};
use pnlk_io::{Error, Format, LoadOptions, Location, PlyEncoding, load, load_with, lzf, parse};
use std::path::PathBuf;

const PTS: [[f32; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [0.0, 1.0, 0.5],
    [0.25, -1.5, 2.0],
];

fn file(dir: &tempfile::TempDir, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.path().join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn err_text(bytes: &[u8], format: Format) -> String {
    match parse(bytes, format, &LoadOptions::default()) {
        Ok(l) => panic!("expected an error, read {} points", l.cloud.len()),
        Err(e) => e.to_string(),
    }
}

fn ply_header(format: &str, extra: &str) -> String {
    format!(
        "ply\nformat {format} 1.0\ncomment made by a test\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
         property uchar red\nelement face 2\nproperty list uchar int vertex_indices\n{extra}end_header\n"
    )
}

fn binary_ply(big: bool) -> Vec<u8> {
    let mut b = ply_header(
        if big {
            "binary_big_endian"
        } else {
            "binary_little_endian"
        },
        "element junk 2\nproperty list int short stuff\nproperty double w\n",
    )
    .into_bytes();
    let f = |b: &mut Vec<u8>, v: f32| {
        b.extend_from_slice(&if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        })
    };
    let i = |b: &mut Vec<u8>, v: i32| {
        b.extend_from_slice(&if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        })
    };
    for p in PTS {
        p.iter().for_each(|&v| f(&mut b, v));
        b.push(200);
    }
    for face in [[0, 1, 2], [0, 2, 3]] {
        b.push(3);
        face.iter().for_each(|&v| i(&mut b, v));
    }
    for _ in 0..2 {
        i(&mut b, 2);
        b.extend_from_slice(&[0, 1, 0, 2]);
        b.extend_from_slice(&[0u8; 8]);
    }
    b
}

#[test]
fn ply_all_encodings_with_extra_elements() {
    let dir = tempfile::tempdir().unwrap();
    let mut ascii = ply_header(
        "ascii",
        "element range_grid 3\nproperty list uchar int vertex_indices\n",
    );
    for p in PTS {
        ascii += &format!("{} {} {} 7\n", p[0], p[1], p[2]);
    }
    ascii += "3 0 1 2\n3 0 2 3\n0\n1 2\r\n0\n";
    for (name, bytes, enc) in [
        ("a.ply", ascii.into_bytes(), "ascii"),
        ("le.ply", binary_ply(false), "binary_little_endian"),
        ("be.ply", binary_ply(true), "binary_big_endian"),
    ] {
        let l = load(file(&dir, name, &bytes)).unwrap();
        assert_eq!((l.format, l.encoding), (Format::Ply, enc));
        assert_eq!(l.cloud.points(), &PTS);
        assert_eq!(l.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(l.faces, 2);
        assert!(l.cloud.normals().is_none());
    }
}

#[test]
fn ply_writer_round_trips_with_normals_and_faces() {
    let dir = tempfile::tempdir().unwrap();
    let normals = vec![
        [0.0, 0.0, 1.0],
        [0.0, 1.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.6, 0.8, 0.0],
    ];
    let c = PointCloud::with_normals(PTS.to_vec(), normals.clone()).unwrap();
    for enc in [PlyEncoding::Binary, PlyEncoding::Ascii] {
        let p = dir.path().join("out.ply");
        pnlk_io::write_ply(&p, &c, &[[0, 1, 2]], enc).unwrap();
        let l = load(&p).unwrap();
        assert_eq!(l.cloud, c);
        assert_eq!(l.triangles, vec![[0, 1, 2]]);
    }
    let p = dir.path().join("out.xyz");
    pnlk_io::save(&p, &c).unwrap();
    assert_eq!(
        load(&p).unwrap().cloud,
        c,
        "xyz keeps normals (unit columns 4–6)"
    );
    assert!(pnlk_io::save(&dir.path().join("x.foo"), &c).is_err());
    assert!(pnlk_io::save(&dir.path().join("e.ply"), &PointCloud::default()).is_err());
    // Nothing but the outputs is left in the folder (temp files are renamed away).
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
}

#[test]
fn ply_malformed() {
    let e = err_text(b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 5\n", Format::Ply);
    assert!(e.contains("line 9") && e.contains("end of file"), "{e}");
    let e = err_text(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 nan 3\n", Format::Ply);
    assert!(e.contains("line 8") && e.contains("non-finite"), "{e}");
    let e = err_text(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 abc 3\n", Format::Ply);
    assert!(e.contains("line 8") && e.contains("abc"), "{e}");
    let e = err_text(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n",
        Format::Ply,
    );
    assert!(e.contains("end_header"), "{e}");
    let e = err_text(b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0", Format::Ply);
    assert!(e.contains("byte") && e.contains("1000000000"), "{e}");
    let mut trunc = binary_ply(false);
    trunc.truncate(trunc.len() - 30);
    let e = err_text(&trunc, Format::Ply);
    assert!(
        e.contains("byte") && (e.contains("end of file") || e.contains("remain")),
        "{e}"
    );
    let e = err_text(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n3 0 1 5\n", Format::Ply);
    assert!(e.contains("vertex 1") || e.contains("vertex 5"), "{e}");
    let e = err_text(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty fluffy z\nend_header\n", Format::Ply);
    assert!(e.contains("line 6") && e.contains("fluffy"), "{e}");
    let e = err_text(b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n", Format::Ply);
    assert!(e.contains("no points"), "{e}");
}

fn pcd(data: &str, fields: &str, n: usize) -> String {
    let k = fields.split(' ').count();
    format!(
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS {fields}\nSIZE {}\nTYPE {}\nCOUNT {}\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n",
        vec!["4"; k].join(" "),
        vec!["F"; k].join(" "),
        vec!["1"; k].join(" ")
    )
}

#[test]
fn pcd_ascii_binary_and_compressed() {
    let dir = tempfile::tempdir().unwrap();
    let mut ascii = pcd("ascii", "x y z rgb", 4);
    for p in PTS {
        ascii += &format!("{} {} {} 4.2e-38\n", p[0], p[1], p[2]);
    }
    let mut bin = pcd("binary", "x y z rgb", 4).into_bytes();
    for p in PTS {
        p.iter()
            .chain(&[1.0])
            .for_each(|v| bin.extend_from_slice(&v.to_le_bytes()));
    }
    // binary_compressed: field-major, LZF, with normals.
    let mut fm = Vec::new();
    for k in 0..3 {
        PTS.iter()
            .for_each(|p| fm.extend_from_slice(&p[k].to_le_bytes()));
    }
    for k in 0..3 {
        PTS.iter()
            .for_each(|_| fm.extend_from_slice(&(if k == 2 { 1.0f32 } else { 0.0 }).to_le_bytes()));
    }
    let c = lzf::compress(&fm);
    let mut comp = pcd("binary_compressed", "x y z normal_x normal_y normal_z", 4).into_bytes();
    comp.extend_from_slice(&(c.len() as u32).to_le_bytes());
    comp.extend_from_slice(&(fm.len() as u32).to_le_bytes());
    comp.extend_from_slice(&c);
    for (name, bytes, enc) in [
        ("a.pcd", ascii.into_bytes(), "ascii"),
        ("b.pcd", bin, "binary"),
        ("c.pcd", comp.clone(), "binary_compressed"),
    ] {
        let l = load(file(&dir, name, &bytes)).unwrap();
        assert_eq!((l.format, l.encoding), (Format::Pcd, enc));
        assert_eq!(l.cloud.points(), &PTS);
    }
    let l = parse(&comp, Format::Pcd, &LoadOptions::default()).unwrap();
    assert_eq!(l.cloud.normals().unwrap(), &[[0.0, 0.0, 1.0]; 4]);
    // Damaged compressed data and wrong sizes fail cleanly.
    let mut bad = comp.clone();
    let n = bad.len();
    bad[n - 3] ^= 0xff;
    bad.truncate(n - 1);
    assert!(parse(&bad, Format::Pcd, &LoadOptions::default()).is_err());
    let e = err_text(pcd("binary", "x y z", 10).as_bytes(), Format::Pcd);
    assert!(e.contains("10 points"), "{e}");
    let e = err_text(
        b"VERSION 0.7\nFIELDS x y\nSIZE 4 4\nTYPE F F\nCOUNT 1 1\nPOINTS 1\nDATA ascii\n1 2\n",
        Format::Pcd,
    );
    assert!(e.contains("`z`"), "{e}");
    let e = err_text(
        b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4\nTYPE F F F\nPOINTS 1\nDATA ascii\n1 2 3\n",
        Format::Pcd,
    );
    assert!(e.contains("SIZE has 2"), "{e}");
}

#[test]
fn pcd_nan_points_fail_or_are_skipped() {
    let mut ascii = pcd("ascii", "x y z", 3);
    ascii += "1 2 3\nnan nan nan\n4 5 6\n";
    let e = err_text(ascii.as_bytes(), Format::Pcd);
    assert!(
        e.contains("line 13") && e.contains("non-finite") && e.contains("--skip-invalid"),
        "{e}"
    );
    let l = parse(
        ascii.as_bytes(),
        Format::Pcd,
        &LoadOptions { skip_invalid: true },
    )
    .unwrap();
    assert_eq!(l.cloud.points(), &[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
    assert_eq!(l.skipped, 1);
}

#[test]
fn off_variants() {
    let body = "0 0 0\n1 0 0\n0 1 0.5\n0.25 -1.5 2\n3 0 1 2\n4 0 1 2 3\n";
    let cases = [
        format!("OFF\n4 2 0\n{body}"),
        format!("OFF4 2 0\n{body}"),
        format!(
            "OFF\r\n# a comment\r\n4 2 0\r\n{}",
            body.replace('\n', "\r\n")
        ),
        format!("OFF\n4 2 0\nend_header\n{body}"),
    ];
    let dir = tempfile::tempdir().unwrap();
    for (i, c) in cases.iter().enumerate() {
        let l = load(file(&dir, &format!("m{i}.off"), c.as_bytes())).unwrap();
        assert_eq!(l.cloud.points(), &PTS, "case {i}");
        assert_eq!(l.faces, 2);
        assert_eq!(l.triangles, vec![[0, 1, 2], [0, 1, 2], [0, 2, 3]]);
    }
    // Content wins over a wrong extension.
    assert_eq!(
        load(file(&dir, "m.txt", cases[1].as_bytes()))
            .unwrap()
            .format,
        Format::Off
    );
    let e = err_text(b"OFF\n3 0 0\n0 0 0\n1 1 1\n", Format::Off);
    assert!(e.contains("3 vertices") && e.contains("found 2"), "{e}");
    let e = err_text(b"OFF\n3 1 0\n0 0 0\n1 1 1\n2 2 2\n3 0 1 9\n", Format::Off);
    assert!(e.contains("line 6") && e.contains("9"), "{e}");
    let e = err_text(b"OFF\n2 0 0\n0 0 0\n1 inf 1\n", Format::Off);
    assert!(e.contains("line 4"), "{e}");
    let e = err_text(b"OFF\n4000000000 0 0\n", Format::Off);
    assert!(e.contains("cannot fit"), "{e}");
}

#[test]
fn obj_stl_xyz_npy() {
    let dir = tempfile::tempdir().unwrap();
    let obj = "# obj\no thing\nv 0 0 0\nv 1 0 0\nvt 0 0\nvn 0 0 1\nv 0 1 0.5\nv 0.25 -1.5 2\nf 1/1/1 2/1/1 3/1/1\nf -4 -2 -1\n";
    let l = load(file(&dir, "m.obj", obj.as_bytes())).unwrap();
    assert_eq!(
        (l.cloud.points(), &l.triangles[..]),
        (&PTS[..], &[[0, 1, 2], [0, 2, 3]][..])
    );
    assert!(err_text(b"v 0 0 0\nf 1 2 3\n", Format::Obj).contains("line 2"));

    let mut ascii = String::from("solid t\n");
    let mut bin = vec![0u8; 80];
    bin.extend_from_slice(&2u32.to_le_bytes());
    for t in [[0, 1, 2], [0, 2, 3]] {
        ascii += "facet normal 0 0 1\nouter loop\n";
        bin.extend_from_slice(&[0u8; 12]);
        for v in t {
            let p: [f32; 3] = PTS[v];
            ascii += &format!("vertex {} {} {}\n", p[0], p[1], p[2]);
            p.iter()
                .for_each(|x| bin.extend_from_slice(&x.to_le_bytes()));
        }
        ascii += "endloop\nendfacet\n";
        bin.extend_from_slice(&[0u8; 2]);
    }
    ascii += "endsolid t\n";
    for (name, bytes, enc) in [
        ("a.stl", ascii.into_bytes(), "ascii"),
        ("b.stl", bin.clone(), "binary"),
    ] {
        let l = load(file(&dir, name, &bytes)).unwrap();
        assert_eq!((l.format, l.encoding), (Format::Stl, enc));
        assert_eq!(l.cloud.points(), &PTS, "shared vertices are merged");
        assert_eq!(l.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    }
    let e = err_text(&bin[..bin.len() - 5], Format::Stl);
    assert!(e.contains("byte 80") && e.contains("2 triangles"), "{e}");

    for (name, text) in [
        ("a.xyz", "0 0 0\n1 0 0\n0 1 0.5\n0.25 -1.5 2\n"),
        (
            "a.csv",
            "x,y,z,intensity\n0,0,0,9\n1,0,0,9\n0,1,0.5,9\n0.25,-1.5,2,9\n",
        ),
        ("a.txt", "//X;Y;Z\n0;0;0\n1;0;0\n0;1;0.5\n0.25;-1.5;2\n"),
        (
            "a.pts",
            "4\n0 0 0 1 2 3\n1 0 0 1 2 3\n0 1 0.5 1 2 3\n0.25 -1.5 2 1 2 3\n",
        ),
        (
            "b.csv",
            "i,z,y,x\n0,0,0,0\n1,0,0,1\n2,0.5,1,0\n3,2,-1.5,0.25\n",
        ),
    ] {
        let l = load(file(&dir, name, text.as_bytes())).unwrap();
        assert_eq!(l.cloud.points(), &PTS, "{name}");
        assert!(l.cloud.normals().is_none(), "{name}");
    }
    let e = err_text(b"1 2 3\n4 5\n", Format::Xyz);
    assert!(e.contains("line 2"), "{e}");

    let npy = |descr: &str, fortran: bool, data: Vec<u8>, shape: &str| {
        let mut h = format!(
            "{{'descr': '{descr}', 'fortran_order': {}, 'shape': {shape}, }}",
            if fortran { "True" } else { "False" }
        );
        while (10 + h.len() + 1) % 64 != 0 {
            h.push(' ');
        }
        h.push('\n');
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend_from_slice(&(h.len() as u16).to_le_bytes());
        b.extend_from_slice(h.as_bytes());
        b.extend_from_slice(&data);
        b
    };
    let c_f8: Vec<u8> = PTS
        .iter()
        .flatten()
        .flat_map(|v| (*v as f64).to_le_bytes())
        .collect();
    let c_f4be: Vec<u8> = PTS.iter().flatten().flat_map(|v| v.to_be_bytes()).collect();
    let f_f4: Vec<u8> = (0..3)
        .flat_map(|k| PTS.iter().map(move |p| p[k]))
        .flat_map(|v| v.to_le_bytes())
        .collect();
    for (i, b) in [
        npy("<f8", false, c_f8.clone(), "(4, 3)"),
        npy(">f4", false, c_f4be, "(4, 3)"),
        npy("<f4", true, f_f4, "(4, 3)"),
    ]
    .iter()
    .enumerate()
    {
        let l = load(file(&dir, &format!("p{i}.npy"), b)).unwrap();
        assert_eq!(l.cloud.points(), &PTS, "npy case {i}");
    }
    let e = err_text(&npy("<f8", false, c_f8.clone(), "(6, 2)"), Format::Npy);
    assert!(e.contains("N×3"), "{e}");
    let e = err_text(&npy("<i4", false, c_f8.clone(), "(4, 3)"), Format::Npy);
    assert!(e.contains("dtype"), "{e}");
    let e = err_text(
        &npy("<f8", false, c_f8[..90].to_vec(), "(4, 3)"),
        Format::Npy,
    );
    assert!(e.contains("byte") && e.contains("96 bytes"), "{e}");
    // A 4×4 .npy is a transform.
    let g = Se3::exp(&Twist::new(0.1, -0.2, 0.3, 1.0, 2.0, 3.0));
    let m: Vec<u8> = g
        .to_rows()
        .iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let back = parse_transform(&npy("<f8", false, m, "(4, 4)")).unwrap();
    assert!((back.to_matrix() - g.to_matrix()).abs().max() < 1e-12);
}

#[test]
fn unknown_missing_and_empty_files() {
    let dir = tempfile::tempdir().unwrap();
    assert!(matches!(
        load(file(&dir, "x.bin", b"\x00\x01")),
        Err(Error::UnknownFormat { .. })
    ));
    let e = load(dir.path().join("missing.ply"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.ply"), "{e}");
    let e = load(file(&dir, "empty.xyz", b"")).unwrap_err().to_string();
    assert!(e.contains("empty.xyz") && e.contains("no points"), "{e}");
    let e = load(file(&dir, "bin.xyz", b"\xff\xfe\x00"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("UTF-8") && e.contains("byte 0"), "{e}");
    let e = load_with(
        file(&dir, "nan.xyz", b"nan 0 0\n"),
        &LoadOptions { skip_invalid: true },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("all 1 points are invalid"), "{e}");
}

#[test]
fn transforms_in_every_format_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let g = Se3::exp(&Twist::new(0.4, -0.1, 0.9, 0.5, -2.0, 3.0));
    for name in ["t.txt", "t.json"] {
        let p = dir.path().join(name);
        write_transform(&p, &g).unwrap();
        let back = read_transform(&p).unwrap();
        assert!(
            (back.to_matrix() - g.to_matrix()).abs().max() < 1e-14,
            "{name}"
        );
    }
    let rows = g.to_rows();
    let bare = serde_json::to_string(&rows).unwrap();
    let reg = format!("{{\"transform\": {bare}, \"iterations\": 7, \"converged\": true}}");
    for text in [bare, reg] {
        let back = parse_transform(text.as_bytes()).unwrap();
        assert!((back.to_matrix() - g.to_matrix()).abs().max() < 1e-14);
    }
    assert!(
        parse_transform(b"1 0 0 0\n0 1 0 0\n0 0 1 0\n").is_ok(),
        "3 rows imply 0 0 0 1"
    );
    let e = parse_transform(b"1 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n").unwrap_err();
    assert_eq!(e.at, Location::Line(1));
    assert!(
        parse_transform(b"2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
            .unwrap_err()
            .message
            .contains("orthonormal")
    );
    assert!(
        parse_transform(b"{\"rotation\": 1}")
            .unwrap_err()
            .message
            .contains("\"transform\"")
    );
    assert!(parse_transform(b"[[1,0,0,0],[0,1,0,0]]").is_err());

    // Twist and (ω, t) rows.
    let p = dir.path().join("rows.csv");
    let tw = RowFormat::Twist.from_se3(&g);
    let wt = RowFormat::RotationTranslation.from_se3(&g);
    write_rows(&p, &[tw, wt]).unwrap();
    let back = pnlk_io::transform::read_rows(&p).unwrap();
    for (row, fmt) in back
        .iter()
        .zip([RowFormat::Twist, RowFormat::RotationTranslation])
    {
        assert!((fmt.to_se3(row).to_matrix() - g.to_matrix()).abs().max() < 1e-12);
    }
    assert_eq!(
        wt[3..],
        [g.translation.x, g.translation.y, g.translation.z],
        "wt keeps the translation as is"
    );
    assert!(
        parse_rows(b"1,2,3,4,5\n")
            .unwrap_err()
            .message
            .contains("6 numbers")
    );
}
