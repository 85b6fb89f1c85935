//! `pnlk register`, `convert` and `bench` end to end. The registration of real bunny pairs uses
//! the learning3d checkpoint in ../shared/fixtures and skips, saying why, when it is absent.

mod common;

use common::{ok, pnlk, s};
use pnlk_geom::Se3;
use pnlk_geom::metrics::PoseError;
use std::path::{Path, PathBuf};

fn shared() -> Option<PathBuf> {
    pnlk_io::shared_for_test(Path::new(env!("CARGO_MANIFEST_DIR")), "")
}

fn transform(json: &str) -> Se3 {
    pnlk_io::transform::parse_transform(json.as_bytes()).unwrap()
}

#[test]
fn registers_perturbed_bunny_pairs_with_the_learning3d_checkpoint() {
    let Some(shared) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let bunny = shared.join("data/stanford_bunny/reconstruction/bun_zipper.ply");
    let model = shared.join("fixtures/learning3d_exp_pnlk_best_model.t7");
    // Our own format, converted from the legacy pickle, gives the same answers.
    let converted = dir.path().join("l3d.safetensors");
    ok(&["convert", s(&model), s(&converted)]);
    for angle in ["30", "60"] {
        for seed in ["1", "2"] {
            let moved = dir.path().join(format!("moved{angle}_{seed}.ply"));
            let truth = transform(&ok(&[
                "perturb",
                s(&bunny),
                "--angle",
                angle,
                "--seed",
                seed,
                "--out",
                s(&moved),
                "--resample",
                "5000",
                "--max-translation",
                "0.05",
            ]));
            // 5000 feature points: with 1000 independently drawn points per cloud this model's
            // max-pooled features carry 2–4° of sampling noise on the bunny.
            let out = ok(&[
                "register",
                s(&moved),
                s(&bunny),
                "--model",
                s(&converted),
                "--json",
                "--points",
                "5000",
            ]);
            let v: serde_json::Value = serde_json::from_str(&out).unwrap();
            let e = PoseError::between(&transform(&out), &truth);
            println!(
                "bunny {angle}° seed {seed}: {e:?}, {} iterations, {}",
                v["iterations"], v["status"]
            );
            assert!(
                e.rotation_deg < 1.0 && e.translation < 0.002,
                "{angle}°: {e:?}"
            );
            for key in [
                "transform",
                "iterations",
                "converged",
                "residual",
                "elapsed_ms",
            ] {
                assert!(v.get(key).is_some(), "register --json lacks {key}");
            }
            let legacy = ok(&[
                "register",
                s(&moved),
                s(&bunny),
                "--model",
                s(&model),
                "--json",
                "--points",
                "5000",
            ]);
            let d = (transform(&legacy).to_matrix() - transform(&out).to_matrix())
                .abs()
                .max();
            assert!(d < 1e-9, "the converted model differs by {d}");
        }
    }
    // --out writes the source moved onto the template.
    let moved = dir.path().join("moved30_1.ply");
    let aligned = dir.path().join("aligned.ply");
    let out = ok(&[
        "register",
        s(&moved),
        s(&bunny),
        "--model",
        s(&model),
        "--out",
        s(&aligned),
        "--trajectory",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(
        v["trajectory"].as_array().unwrap().len(),
        v["iterations"].as_u64().unwrap() as usize + 1
    );
    let a = pnlk_io::load(&aligned).unwrap().cloud;
    let b = pnlk_io::load(&bunny).unwrap().cloud;
    let tree = pnlk_geom::NearestNeighbors::new(b.points()).unwrap();
    let med =
        pnlk_geom::knn::median(&pnlk_geom::knn::nearest_distances(&tree, a.points())).unwrap();
    assert!(med < 0.001, "aligned source median distance {med}");
}

#[test]
fn register_uses_the_built_in_model_by_default() {
    // A shape of a family training never saw (a chair), sampled twice independently; the
    // source turned by 30°.
    let dir = tempfile::tempdir().unwrap();
    let mesh = pnlk_data::procedural::Family::Chair.make(&mut pnlk_geom::rng(5));
    let mut dense = mesh
        .sample_surface(20_000, &mut pnlk_geom::rng(6))
        .unwrap()
        .without_normals();
    dense.normalize_unit_box().unwrap();
    let template = dir.path().join("t.ply");
    pnlk_io::save(
        &template,
        &dense.resample(1000, &mut pnlk_geom::rng(7)).unwrap(),
    )
    .unwrap();
    let mut successes = 0;
    for seed in 0..4 {
        let spec = pnlk_data::pairs::PairSpec {
            angle_deg: 30.0,
            resample: Some(1000),
            seed,
            ..Default::default()
        };
        let pair = pnlk_data::pairs::make_pair(&dense, &spec).unwrap();
        let source = dir.path().join(format!("s{seed}.ply"));
        pnlk_io::save(&source, &pair.source).unwrap();
        let out = ok(&["register", s(&source), s(&template), "--json"]);
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["model"], "pnlk", "{out}");
        let est =
            pnlk_io::transform::parse_transform(v["transform"].to_string().as_bytes()).unwrap();
        let e = PoseError::between(&est, &pair.truth);
        if e.rotation_deg < 5.0 && e.translation < 0.02 {
            successes += 1;
        }
    }
    assert!(successes >= 3, "{successes}/4 pairs registered within 5°");
}

#[test]
fn register_with_bad_input_fails_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.xyz");
    std::fs::write(&a, "0 0 0\n1 0 0\n0 1 0\n0 0 1\n").unwrap();
    let bad = dir.path().join("bad.t7");
    std::fs::write(&bad, b"\x80\x02garbage").unwrap();
    let o = pnlk(&["register", s(&a), s(&a), "--model", s(&bad)]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("bad.t7") && e.lines().count() == 1,
        "{e}"
    );
}

#[test]
fn bench_json_has_the_documented_keys() {
    let out = ok(&["bench", "--quick", "--json", "--repeats", "1"]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["register_ms"]["1000"].as_f64().unwrap() > 0.0);
    assert!(v["register_default_ms"]["1000"].as_f64().unwrap() > 0.0);
    assert!(v["register_searched_ms"]["1000"].as_f64().unwrap() > 0.0);
    assert!(v["cold_register_ms"].as_f64().unwrap() > 0.0);
    if cfg!(target_os = "linux") {
        // A first registration touches fresh memory.
        assert!(v["cold_register_minor_faults"].as_u64().unwrap() > 0);
    }
    assert!(v["forward_ms"]["1000"].as_f64().unwrap() > 0.0);
    // The forward in the default precision, and in f32 (the same row where that is f32).
    assert!(v["forward_ms_fp32"]["1000"].as_f64().unwrap() > 0.0);
    match v["precision"].as_str().unwrap() {
        "f32" => assert!(v["register_default_ms_fp32"].is_null()),
        "bf16" => assert!(v["register_searched_ms_fp32"]["1000"].as_f64().unwrap() > 0.0),
        p => panic!("precision {p}"),
    }
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
        assert!(v["fma_peak_gflops"].as_f64().unwrap() > 0.0);
        assert!(v["register_floor_ratio"]["1000"].as_f64().unwrap() > 0.0);
    }
    assert_eq!(v["model"], "built-in");
    assert!(v["batch32_pairs_per_s"].as_f64().unwrap() > 0.0);
    assert!(v["threads"].as_u64().unwrap() >= 1);
    for key in ["kdtree/point-to-point/10", "brute_force/point-to-plane/50"] {
        assert!(
            v["icp_ms"][key]["1000"].as_f64().unwrap() > 0.0,
            "bench lacks ICP row {key}"
        );
    }
}

/// 3000 points of the asymmetric assembly (seeded) written to `dir/t.ply`.
fn assembly_file(dir: &Path, seed: u64) -> PathBuf {
    let cloud = pnlk_geom::shapes::asymmetric_assembly()
        .sample_surface(3000, &mut pnlk_geom::rng(seed))
        .unwrap()
        .without_normals();
    let template = dir.join("t.ply");
    pnlk_io::write_ply(&template, &cloud, &[], pnlk_io::PlyEncoding::Binary).unwrap();
    template
}

#[test]
fn icp_command_and_lk_refinement() {
    let dir = tempfile::tempdir().unwrap();
    let template = assembly_file(dir.path(), 1);
    let moved = dir.path().join("m.ply");
    let truth = transform(&ok(&[
        "perturb",
        s(&template),
        "--angle",
        "20",
        "--seed",
        "4",
        "--out",
        s(&moved),
        "--resample",
        "2000",
        "--max-translation",
        "0.1",
    ]));
    for method in ["point-to-point", "point-to-plane"] {
        let out = ok(&["icp", s(&moved), s(&template), "--method", method, "--json"]);
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        for key in [
            "transform",
            "iterations",
            "converged",
            "residual",
            "elapsed_ms",
            "rmse",
            "fitness",
        ] {
            assert!(v.get(key).is_some(), "icp --json lacks {key}");
        }
        let e = PoseError::between(&transform(&out), &truth);
        assert!(
            e.rotation_deg < 1e-3 && e.translation < 1e-4,
            "{method}: {e:?}"
        );
    }
    // --init: the output of one command is the next one's start; from the truth ICP stays.
    let t = dir.path().join("truth.json");
    pnlk_io::transform::write_transform(&t, &truth).unwrap();
    let out = ok(&[
        "icp",
        s(&moved),
        s(&template),
        "--init",
        s(&t),
        "--json",
        "--brute-force",
        "--max-iter",
        "3",
    ]);
    assert!(PoseError::between(&transform(&out), &truth).rotation_deg < 1e-3);
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "{\"transform\": [[1, 0], [0, 1]]}").unwrap();
    let o = pnlk(&["icp", s(&moved), s(&template), "--init", s(&bad)]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("bad.json"));

    let Some(shared) = shared() else { return };
    let model = shared.join("fixtures/learning3d_exp_pnlk_best_model.t7");
    let out = ok(&[
        "register",
        s(&moved),
        s(&template),
        "--model",
        s(&model),
        "--refine",
        "icp",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let refined = PoseError::between(&transform(&out), &truth);
    let coarse = PoseError::between(
        &pnlk_io::transform::parse_transform(v["stages"]["lk"].to_string().as_bytes()).unwrap(),
        &truth,
    );
    println!("LK {coarse:?} → LK+ICP {refined:?}");
    assert!(
        refined.rotation_deg < 0.01 && refined.translation < 1e-3,
        "{refined:?}"
    );
    assert!(v["stages"]["icp"]["fitness"].as_f64().unwrap() > 0.99);
}

#[test]
fn train_lk_runs_resumes_and_its_model_registers() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("tiny.toml");
    std::fs::write(&cfg, "epochs = 1\nbatch_size = 4\npoints = 32\nshapes_per_family = 1\nval_shapes_per_family = 1\niterations = 2\n[model]\nwidths = [3, 8, 16]\n").unwrap();
    let out = dir.path().join("run");
    let said = ok(&["train", "lk", "--config", s(&cfg), "--out", s(&out)]);
    assert!(said.contains("trained 1 epochs"), "{said}");
    let said = ok(&["train", "lk", "--out", s(&out), "--resume", "--epochs", "2"]);
    assert!(said.contains("trained 2 epochs"), "{said}");
    assert_eq!(
        std::fs::read_to_string(out.join("log.csv"))
            .unwrap()
            .lines()
            .count(),
        3
    );
    // The trained model is a pnlk model that register reads.
    let a = dir.path().join("a.xyz");
    std::fs::write(
        &a,
        (0..50)
            .map(|i| {
                format!(
                    "{} {} {}\n",
                    (i % 7) as f32 * 0.1,
                    (i % 5) as f32 * 0.13,
                    (i % 3) as f32 * 0.2
                )
            })
            .collect::<String>(),
    )
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&ok(&[
        "register",
        s(&a),
        s(&a),
        "--model",
        s(&out.join("best.safetensors")),
        "--json",
    ]))
    .unwrap();
    assert_eq!(v["model"], "pnlk");
    let o = pnlk(&[
        "train",
        "lk",
        "--out",
        s(&dir.path().join("x")),
        "--config",
        s(&dir.path().join("missing.toml")),
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("missing.toml"));
}

/// `register --scan` and `icp --scan` on a scan the test makes: the part of a shape a sensor
/// at the origin sees, 3.5 units in front of it, turned by 10°; the model a mesh file.
#[test]
fn scan_to_model_registration_from_the_command_line() {
    use nalgebra::Vector3;
    use pnlk_geom::{partial::seen_from, rng, shapes};
    let dir = tempfile::tempdir().unwrap();
    let mesh = shapes::asymmetric_assembly();
    // The model in about a unit box; the scan a fresh sample of the same surface.
    let b = mesh
        .sample_surface(2000, &mut rng(0))
        .unwrap()
        .bounding_box()
        .unwrap();
    let centre: [f32; 3] = std::array::from_fn(|i| (b.min[i] + b.max[i]) / 2.0);
    let unit = pnlk_geom::TriangleMesh {
        vertices: mesh
            .vertices
            .iter()
            .map(|v| std::array::from_fn(|i| (v[i] - centre[i]) / b.max_extent()))
            .collect(),
        triangles: mesh.triangles.clone(),
    };
    let whole = unit
        .sample_surface(6000, &mut rng(1))
        .unwrap()
        .without_normals();
    let model = dir.path().join("model.off");
    let mut off = format!("OFF\n{} {} 0\n", unit.vertices.len(), unit.triangles.len());
    for v in &unit.vertices {
        off += &format!("{} {} {}\n", v[0], v[1], v[2]);
    }
    for t in &unit.triangles {
        off += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
    }
    std::fs::write(&model, off).unwrap();
    let to_scan = Se3::from_rotation_vector_translation(
        &(Vector3::new(0.3, 1.0, -0.4).normalize() * 10f64.to_radians()),
        &Vector3::new(0.2, -0.1, 3.5),
    );
    let seen = seen_from(whole.transformed(&to_scan).points(), [0.0; 3]).unwrap();
    let scan = dir.path().join("scan.xyz");
    pnlk_io::write_xyz(&scan, &pnlk_geom::PointCloud::new(seen)).unwrap();
    let truth = to_scan.inverse();

    // `icp --scan` as `eval partial` runs it: trimmed point-to-plane, 3 iterations a pass.
    let icp_scan = |scan: &Path, extra: &[&str]| {
        let mut args = vec![
            "icp",
            s(scan),
            s(&model),
            "--scan",
            "--visibility",
            "mean-depth",
            "--method",
            "point-to-plane",
            "--trim",
            "0.2",
            "--max-iter",
            "3",
            "--json",
        ];
        args.extend_from_slice(extra);
        ok(&args)
    };
    let out = icp_scan(&scan, &[]);
    let e = PoseError::between(&transform(&out), &truth);
    assert!(
        e.rotation_deg < 1.0 && e.translation < 0.02,
        "icp --scan: {e:?}: {out}"
    );
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["mode"], "scan");
    assert!(v["passes"].as_u64().unwrap() >= 2 && v["visible"].as_u64().unwrap() > 0);
    // Turned 150°, beyond the passes' basin: `--search auto` finds it from turned starts.
    let turned = Se3::from_rotation_vector_translation(
        &(Vector3::new(0.3, 1.0, -0.4).normalize() * 150f64.to_radians()),
        &Vector3::new(0.2, -0.1, 3.5),
    );
    let far = dir.path().join("far.xyz");
    let seen = seen_from(whole.transformed(&turned).points(), [0.0; 3]).unwrap();
    pnlk_io::write_xyz(&far, &pnlk_geom::PointCloud::new(seen)).unwrap();
    // The sensor written with minus signs (the origin still): negative coordinates parse.
    let icp_far = |search| icp_scan(&far, &["--sensor", "-0.0,0,-0", "--search", search]);
    let (local, searched) = (icp_far("off"), icp_far("auto"));
    let e = PoseError::between(&transform(&local), &turned.inverse());
    assert!(
        e.rotation_deg > 20.0,
        "icp --scan --search off: {e:?}: {local}"
    );
    let e = PoseError::between(&transform(&searched), &turned.inverse());
    assert!(
        e.rotation_deg < 1.0 && e.translation < 0.02,
        "icp --scan --search auto: {e:?}: {searched}"
    );
    let v: serde_json::Value = serde_json::from_str(&searched).unwrap();
    assert_eq!(v["searched"], true, "{searched}");
    // Two whole clouds have no search here: a named error.
    let o = pnlk(&["icp", s(&far), s(&model), "--search", "auto"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--scan"));

    let out = ok(&[
        "register",
        s(&scan),
        s(&model),
        "--scan",
        "--visibility",
        "mean-depth",
        "--refine",
        "icp",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["stages"]["lk"]["passes"].as_u64().unwrap() >= 1, "{out}");
    assert!(
        v["stages"]["icp"]["residual"].as_f64().unwrap().is_finite(),
        "{out}"
    );
    // With --scan `auto` precision is f32 (bf16 left real scans far off).
    assert_eq!(v["precision"], "f32", "{out}");
    // With --scan the default model is the built-in partial-view one.
    let e = PoseError::between(&transform(&out), &truth);
    assert!(
        e.rotation_deg < 1.0 && e.translation < 0.02,
        "register --scan --refine icp: {e:?}: {out}"
    );
    // The whole-shape model by name; a name that is neither a file nor a built-in model.
    let out = ok(&[
        "register",
        s(&scan),
        s(&model),
        "--scan",
        "--visibility",
        "mean-depth",
        "--model",
        "built-in",
        "--json",
    ]);
    assert!(transform(&out).translation.iter().all(|v| v.is_finite()));
    let o = pnlk(&[
        "register",
        s(&scan),
        s(&model),
        "--scan",
        "--visibility",
        "mean-depth",
        "--model",
        "no-such-model",
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no-such-model"));

    // A sensor given wrong, or inside the object, is named.
    let o = pnlk(&["register", s(&scan), s(&model), "--scan", "--sensor", "1,2"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("three numbers"));
    let o = pnlk(&[
        "icp",
        s(&scan),
        s(&model),
        "--scan",
        "--visibility",
        "mean-depth",
        "--sensor",
        "0.2,-0.1,3.5",
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("inside the model"));
}

#[test]
fn goicp_and_the_search_find_a_pair_turned_by_160_degrees() {
    let dir = tempfile::tempdir().unwrap();
    let template = assembly_file(dir.path(), 2);
    let moved = dir.path().join("m.ply");
    // A subset of the template's own points, turned by 160°.
    let truth = transform(&ok(&[
        "perturb",
        s(&template),
        "--angle",
        "160",
        "--seed",
        "7",
        "--out",
        s(&moved),
        "--resample",
        "300",
        "--max-translation",
        "0.1",
    ]));
    let out = ok(&[
        "goicp",
        s(&moved),
        s(&template),
        "--points",
        "150",
        "--grid",
        "48",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    for key in [
        "transform",
        "iterations",
        "converged",
        "status",
        "rmse",
        "confidence",
        "icp_runs",
    ] {
        assert!(v.get(key).is_some(), "goicp --json lacks {key}");
    }
    assert_eq!(v["method"], "go-icp");
    let e = PoseError::between(&transform(&out), &truth);
    assert!(e.within(1.0, 0.01), "Go-ICP: {e:?}");
    // The same pair through register: the search says it ran, and the result is the truth's.
    let out = ok(&[
        "register",
        s(&moved),
        s(&template),
        "--json",
        "--overlap",
        "off",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["search"]["won"], true, "{out}");
    let e = PoseError::between(&transform(&out), &truth);
    assert!(e.within(5.0, 0.02), "register --search auto: {e:?}");
    let out = ok(&[
        "register",
        s(&moved),
        s(&template),
        "--json",
        "--search",
        "off",
    ]);
    assert!(serde_json::from_str::<serde_json::Value>(&out).unwrap()["search"].is_null());
    // Settings out of range are one clear line each.
    for (args, says) in [
        (
            vec!["goicp", s(&moved), s(&template), "--trim", "0.95"],
            "trim",
        ),
        (
            vec!["register", s(&moved), s(&template), "--search-grid", "0"],
            "search grid",
        ),
    ] {
        let o = pnlk(&args);
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(says), "{err}");
    }
}

#[test]
fn raw_bunny_scans_land_on_the_model_from_their_scanner_frames() {
    let Some(shared) = shared() else { return };
    let data = shared.join("data/stanford_bunny/data");
    let model = shared.join("data/stanford_bunny/reconstruction/bun_zipper_res2.ply");
    let poses = pnlk_io::poses::read_stanford_conf(&data.join("bun.conf")).unwrap();
    // The two scans that the bf16 last layer left 125° and 20° off (they start 146° and 34°
    // from their poses); in f32, `auto`'s arithmetic with --scan, both land within 1.2° (4.2°
    // before the last loop took the shared part, `pnlk::scan::SHARED_PART_FACTOR`).
    for name in ["ear_back.ply", "bun045.ply"] {
        let truth = poses.iter().find(|p| p.file == name).unwrap().scan_to_world;
        let out = ok(&[
            "register",
            s(&data.join(name)),
            s(&model),
            "--scan",
            "--sensor",
            "0,0,1",
            "--json",
        ]);
        let e = PoseError::between(&transform(&out), &truth);
        assert!(e.rotation_deg < 3.0, "{name}: {e:?}: {out}");
    }
}
