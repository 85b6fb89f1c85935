//! The `pnlk` binary end to end, on files the tests write themselves.

mod common;

use common::{ok, pnlk, s};
use pnlk_geom::{PointCloud, Se3, rng, shapes};
use pnlk_io::PlyEncoding;
use std::path::{Path, PathBuf};

/// Runs a command that must fail; returns its stderr, checked to be one line.
fn fails(args: &[&str]) -> String {
    let o = pnlk(args);
    assert!(!o.status.success(), "pnlk {args:?} should fail");
    let e = String::from_utf8(o.stderr).unwrap();
    assert_eq!(e.trim_end().lines().count(), 1, "one line of error: {e}");
    assert!(e.starts_with("error: "), "{e}");
    e
}

fn write_box(dir: &Path) -> (PathBuf, PointCloud) {
    let mesh = shapes::asymmetric_assembly();
    let cloud = mesh
        .sample_surface(500, &mut rng(1))
        .unwrap()
        .without_normals();
    let path = dir.join("shape.ply");
    pnlk_io::write_ply(&path, &cloud, &[], PlyEncoding::Ascii).unwrap();
    (path, cloud)
}

#[test]
fn info_json_reports_counts_bbox_and_normals() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = shapes::cuboid([2.0, 1.0, 0.5]);
    let cloud = PointCloud::new(mesh.vertices.clone());
    let path = dir.path().join("box.ply");
    pnlk_io::write_ply(&path, &cloud, &mesh.triangles, PlyEncoding::Binary).unwrap();
    let v: serde_json::Value = serde_json::from_str(&ok(&["info", s(&path), "--json"])).unwrap();
    assert_eq!(v["format"], "ply");
    assert_eq!(v["points"], 8);
    assert_eq!(v["faces"], 12);
    assert_eq!(v["bbox_min"], serde_json::json!([-1.0, -0.5, -0.25]));
    assert_eq!(v["bbox_max"], serde_json::json!([1.0, 0.5, 0.25]));
    assert_eq!(v["has_normals"], false);
    let text = ok(&["info", s(&path)]);
    assert!(
        text.contains("points:   8") && text.contains("faces:    12"),
        "{text}"
    );
}

#[test]
fn perturb_writes_a_copy_that_the_printed_truth_maps_back() {
    let dir = tempfile::tempdir().unwrap();
    let (path, cloud) = write_box(dir.path());
    let out = dir.path().join("moved.ply");
    let printed = ok(&[
        "perturb",
        s(&path),
        "--angle",
        "60",
        "--seed",
        "3",
        "--out",
        s(&out),
    ]);
    let gt = pnlk_io::transform::parse_transform(printed.as_bytes()).unwrap();
    let moved = pnlk_io::load(&out).unwrap().cloud;
    assert_eq!(moved.len(), cloud.len());
    let back = moved.transformed(&gt);
    for (p, q) in back.points().iter().zip(cloud.points()) {
        assert!((0..3).all(|i| (p[i] - q[i]).abs() < 1e-5), "{p:?} vs {q:?}");
    }
    // The moved copy really is rotated by 60°: the truth's angle.
    assert!((gt.angle_deg() - 60.0).abs() < 1e-6);
    // Seeded: the same seed gives the same output; the truth file matches stdout.
    let truth = dir.path().join("gt.json");
    let again = ok(&[
        "perturb",
        s(&path),
        "--angle",
        "60",
        "--seed",
        "3",
        "--out",
        s(&out),
        "--truth",
        s(&truth),
    ]);
    assert_eq!(printed, again);
    let from_file = pnlk_io::transform::read_transform(&truth).unwrap();
    assert!((from_file.to_matrix() - gt.to_matrix()).abs().max() < 1e-14);
    // Resampled: N points, each a moved original point.
    let out2 = dir.path().join("moved.xyz");
    let printed = ok(&[
        "perturb",
        s(&path),
        "--angle",
        "30",
        "--out",
        s(&out2),
        "--resample",
        "200",
        "--max-translation",
        "0",
    ]);
    let gt: Se3 = pnlk_io::transform::parse_transform(printed.as_bytes()).unwrap();
    assert_eq!(gt.translation.norm(), 0.0);
    let moved = pnlk_io::load(&out2).unwrap().cloud.transformed(&gt);
    assert_eq!(moved.len(), 200);
    let tree = pnlk_geom::NearestNeighbors::new(cloud.points()).unwrap();
    assert!(moved.points().iter().all(|p| tree.nearest(p).1 < 1e-9));
}

#[test]
fn sample_draws_points_on_the_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = shapes::cuboid([2.0, 2.0, 2.0]);
    let off = dir.path().join("cube.off");
    let mut text = format!("OFF\n{} {} 0\n", mesh.vertices.len(), mesh.triangles.len());
    mesh.vertices
        .iter()
        .for_each(|v| text += &format!("{} {} {}\n", v[0], v[1], v[2]));
    mesh.triangles
        .iter()
        .for_each(|t| text += &format!("3 {} {} {}\n", t[0], t[1], t[2]));
    std::fs::write(&off, text).unwrap();
    let out = dir.path().join("samples.ply");
    ok(&[
        "sample",
        s(&off),
        "-n",
        "3000",
        "--out",
        s(&out),
        "--seed",
        "5",
    ]);
    let c = pnlk_io::load(&out).unwrap().cloud;
    assert_eq!(c.len(), 3000);
    assert!(c.normals().is_some());
    for p in c.points() {
        let m = p.iter().fold(0f32, |a, v| a.max(v.abs()));
        assert!((m - 1.0).abs() < 1e-5, "{p:?} is off the cube surface");
    }
    let (cloud_only, _) = write_box(dir.path());
    let e = fails(&["sample", s(&cloud_only), "-n", "10", "--out", s(&out)]);
    assert!(e.contains("no faces"), "{e}");
}

#[test]
fn bad_input_gives_one_clear_line_and_a_failure_code() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.ply");
    let e = fails(&["info", s(&missing)]);
    assert!(e.contains("nope.ply"), "{e}");
    let bad = dir.path().join("bad.off");
    std::fs::write(&bad, "OFF\n3 0 0\n0 0 0\n1 x 1\n2 2 2\n").unwrap();
    let e = fails(&["info", s(&bad), "--json"]);
    assert!(
        e.contains("bad.off") && e.contains("line 4") && e.contains("\"x\""),
        "{e}"
    );
    let nan = dir.path().join("nan.xyz");
    std::fs::write(&nan, "0 0 0\n1 1 1\nnan 0 0\n").unwrap();
    let e = fails(&["info", s(&nan)]);
    assert!(e.contains("line 3") && e.contains("non-finite"), "{e}");
    let v: serde_json::Value =
        serde_json::from_str(&ok(&["info", s(&nan), "--json", "--skip-invalid"])).unwrap();
    assert_eq!(
        (v["points"].as_u64(), v["skipped_invalid"].as_u64()),
        (Some(2), Some(1))
    );
    let (shape, _) = write_box(dir.path());
    let out = dir.path().join("o.ply");
    let e = fails(&["perturb", s(&shape), "--angle", "270", "--out", s(&out)]);
    assert!(e.contains("270"), "{e}");
    assert!(!out.exists(), "no output after a failure");
    let e = fails(&[
        "perturb",
        s(&shape),
        "--angle",
        "10",
        "--out",
        s(&dir.path().join("o.weird")),
    ]);
    assert!(e.contains("o.weird"), "{e}");
    // Usage errors (clap) fail too.
    assert!(!pnlk(&["perturb", s(&shape)]).status.success());
}

#[test]
fn help_explains_every_command_and_flag() {
    let top = ok(&["--help"]);
    for c in ["info", "perturb", "sample", "demo"] {
        assert!(top.contains(c), "{top}");
    }
    let h = ok(&["perturb", "--help"]);
    for flag in [
        "--angle",
        "--seed",
        "--out",
        "--max-translation",
        "--resample",
        "--noise",
        "--truth",
        "--skip-invalid",
    ] {
        assert!(h.contains(flag), "perturb --help lacks {flag}");
    }
    assert!(ok(&["info", "--help"]).contains("--json"));
    assert!(ok(&["sample", "--help"]).contains("--seed"));
}

#[test]
fn demo_prints_a_row_per_angle() {
    let run = |extra: &[&str]| {
        let mut args = vec![
            "demo",
            "--trials",
            "1",
            "--points",
            "200",
            "--data",
            "/nonexistent",
        ];
        args.extend_from_slice(extra);
        let out = ok(&args);
        let rows: Vec<String> = out
            .lines()
            .filter(|l| l.contains("built-in shapes"))
            .map(String::from)
            .collect();
        assert!(out.contains("ICP"), "the demo says which method it ran");
        (out, rows)
    };
    // Quick by default: 0°, 30°, 60°, 90°.
    let (out, rows) = run(&[]);
    assert_eq!(rows.len(), 4, "{out}");
    assert!(rows[1].contains("30°") && rows[3].contains("90°"), "{out}");
    // --full: every 10°.
    let (out, rows) = run(&["--full"]);
    assert_eq!(rows.len(), 10, "{out}");
    assert!(rows[0].contains("0°") && rows[9].contains("90°"), "{out}");
}

/// The argument space a little: sizes 0 and 1, the largest seed, empty lists, negative and
/// huge values. Every run ends without a panic, and a failure says why in one `error:` line
/// (or clap's usage message).
#[test]
fn no_flag_value_panics() {
    let dir = tempfile::tempdir().unwrap();
    let (shape, _) = write_box(dir.path());
    let shape = s(&shape).to_string();
    let out = dir.path().join("out");
    let out = s(&out).to_string();
    let max = u64::MAX.to_string();
    let runs: Vec<Vec<&str>> = vec![
        vec![
            "register",
            &shape,
            &shape,
            "--points",
            "0",
            "--max-iter",
            "1",
        ],
        vec![
            "register",
            &shape,
            &shape,
            "--points",
            "1",
            "--max-iter",
            "1",
        ],
        vec!["register", &shape, &shape, "--points", "3", "--seed", &max],
        vec![
            "register",
            &shape,
            &shape,
            "--max-iter",
            "0",
            "--xtol",
            "-1",
        ],
        vec!["register", &shape, &shape, "--delta", "0"],
        vec!["register", &shape, &shape, "--delta", "nan", "--json"],
        vec![
            "register",
            &shape,
            &shape,
            "--refine",
            "icp",
            "--refine-max-iter",
            "0",
        ],
        vec![
            "register",
            &shape,
            &shape,
            "--refine",
            "icp",
            "--refine-max-distance",
            "-1",
        ],
        vec!["icp", &shape, &shape, "--max-iter", "0"],
        vec!["icp", &shape, &shape, "--trim", "1"],
        vec!["icp", &shape, &shape, "--trim", "-0.5"],
        vec!["icp", &shape, &shape, "--max-distance", "0"],
        vec!["sample", &shape, "--points", "0", "--out", &out],
        vec![
            "sample", &shape, "--points", "1", "--seed", &max, "--out", &out,
        ],
        vec![
            "perturb", &shape, "--angle", "180", "--seed", &max, "--out", &out,
        ],
        vec!["perturb", &shape, "--angle", "nan", "--out", &out],
        vec![
            "perturb",
            &shape,
            "--angle",
            "10",
            "--resample",
            "0",
            "--out",
            &out,
        ],
        vec![
            "perturb", &shape, "--angle", "10", "--noise", "-1", "--out", &out,
        ],
        vec!["eval", "time", "--out", &out, "--sizes", "0"],
        vec![
            "eval",
            "time",
            "--out",
            &out,
            "--sizes",
            "16",
            "--repeats",
            "0",
        ],
        vec!["eval", "angle", "--out", &out, "--trials", "0"],
        vec!["eval", "angle", "--out", &out, "--step", "0"],
        vec![
            "eval",
            "angle",
            "--out",
            &out,
            "--trials",
            "1",
            "--max-angle",
            "0",
            "--points",
            "1",
            "--shapes",
            "1",
        ],
        vec![
            "eval",
            "angle",
            "--out",
            &out,
            "--trials",
            "1",
            "--max-angle",
            "0",
            "--shapes",
            "0",
        ],
        vec!["eval", "angle", "--out", &out, "--methods", ""],
        vec!["eval", "angle", "--out", &out, "--protocols", ""],
        vec![
            "eval", "noise", "--out", &out, "--trials", "1", "--noise", "", "--shapes", "1",
        ],
        vec![
            "eval", "cost", "--out", &out, "--steps", "0", "--points", "1",
        ],
        vec![
            "eval", "cost", "--out", &out, "--steps", "1", "--seed", &max,
        ],
        vec!["demo", "--points", "1"],
        vec!["demo", "--trials", "0"],
        vec!["bench", "--repeats", "0"],
        vec!["train", "lk", "--out", &out, "--epochs", "0"],
        vec!["train", "lk", "--out", &out, "--batch-size", "0"],
        vec!["train", "lk", "--out", &out, "--points", "1"],
        vec!["train", "lk", "--out", &out, "--data", "nowhere.off"],
        vec!["train", "classifier", "--out", &out, "--batch-size", "1"],
    ];
    // Settings that leave nothing to run are errors, not empty reports.
    for args in [
        vec![
            "eval", "angle", "--out", &out, "--trials", "1", "--shapes", "0",
        ],
        vec!["eval", "noise", "--out", &out, "--trials", "0"],
        vec![
            "eval", "angle", "--out", &out, "--trials", "1", "--points", "1",
        ],
    ] {
        let e = fails(&args);
        assert!(e.contains("shapes") || e.contains("trial"), "{e}");
    }
    for args in &runs {
        let o = pnlk(args);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_ne!(o.status.code(), Some(101), "pnlk {args:?} panicked: {e}");
        assert!(!e.contains("panicked"), "pnlk {args:?}: {e}");
        if !o.status.success() {
            assert!(e.starts_with("error: "), "pnlk {args:?}: {e}");
            let usage = e.contains("Usage:") || e.contains("For more information");
            assert!(
                usage || e.trim_end().lines().count() == 1,
                "pnlk {args:?}: {e}"
            );
        }
    }
}

#[cfg(unix)]
#[test]
fn output_into_a_closed_pipe_ends_quietly_instead_of_panicking() {
    use std::os::unix::process::ExitStatusExt;
    use std::process::{Command, Stdio};
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = write_box(dir.path());
    let mut child = Command::new(env!("CARGO_BIN_EXE_pnlk"))
        .args(["info", s(&path)])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The reader goes away before the command prints (`pnlk … | head -0`).
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        out.status.success() || out.status.signal() == Some(13),
        "{:?}: {err}",
        out.status
    );
}
