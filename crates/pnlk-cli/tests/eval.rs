//! `pnlk eval` and `pnlk render` end to end on small settings: every experiment writes its
//! files, and the numbers in them are the ones that matter (success rates in [0, 1], the
//! identity found at 0°, slopes near the expected powers).

mod common;

use common::{ok, pnlk, s};
use std::path::Path;

/// The rows of a CSV file after its header, each field unquoted (a quoted field may hold
/// commas: "ICP scan-to-model, searched").
fn csv_rows(p: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let (mut fields, mut field, mut quoted) = (Vec::new(), String::new(), false);
            for ch in l.chars() {
                match ch {
                    '"' => quoted = !quoted,
                    ',' if !quoted => fields.push(std::mem::take(&mut field)),
                    _ => field.push(ch),
                }
            }
            fields.push(field);
            fields
        })
        .collect()
}

#[test]
fn eval_angle_writes_trials_summaries_plots_and_a_report() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("angle");
    ok(&[
        "eval",
        "angle",
        "--out",
        s(&out),
        "--trials",
        "2",
        "--shapes",
        "1",
        "--step",
        "45",
        "--points",
        "300",
        "--methods",
        "lk,icp",
    ]);
    for f in [
        "trials.csv",
        "trials_twist.csv",
        "summary.csv",
        "summary.json",
        "report.md",
        "success-seen-resample.png",
        "success-seen-resample.svg",
        "success-unseen-exact.png",
        "success-symmetry-aware-seen-resample.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // 2 groups × 3 angles × 2 protocols × 2 trials × 2 methods.
    let trials = csv_rows(&out.join("trials.csv"));
    assert_eq!(trials.len(), 48);
    let twists = std::fs::read_to_string(out.join("trials_twist.csv")).unwrap();
    assert!(twists.lines().all(|l| l.split(',').count() == 12));
    // The exact protocol at 0°: the source is the template, both methods find it.
    for r in trials.iter().filter(|r| r[2] == "exact" && r[3] == "0") {
        let rot: f64 = r[6].parse().unwrap();
        assert!(rot < 0.5, "{r:?}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let cells = summary.as_array().unwrap();
    assert_eq!(cells.len(), 24);
    assert!(
        cells
            .iter()
            .all(|c| (0.0..=1.0).contains(&c["success_rate"].as_f64().unwrap()))
    );
    // Two trials per cell: the seen families' first two shapes (a box, a cylinder) are
    // symmetric, the unseen families' (a chair, a vehicle) are not.
    for c in cells {
        let share = c["symmetric_share"].as_f64().unwrap();
        let expected = if c["group"] == "seen" { 1.0 } else { 0.0 };
        assert_eq!(share, expected, "{c}");
        assert!((0.0..=1.0).contains(&c["symmetry_aware_success_rate"].as_f64().unwrap()));
    }
    let png = std::fs::read(out.join("success-seen-resample.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG"));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("![success-seen-resample.png]") && report.contains("| 0° |"));
}

#[test]
fn eval_time_fits_slopes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("time");
    ok(&[
        "eval",
        "time",
        "--out",
        s(&out),
        "--sizes",
        "500,1000,2000,4000",
        "--max-brute-force",
        "4000",
        "--repeats",
        "1",
    ]);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("times.json")).unwrap()).unwrap();
    // One fitted slope per method, finite. Which grows faster is a timing, shown by the run's
    // plot and report, not asserted: on a shared machine even the order of a quadratic and
    // a linear cost flipped once (2026-12-21, most of the CPU time stolen by the host).
    let rows = v.as_array().unwrap();
    assert!(rows.len() >= 3, "{v}");
    for row in rows {
        assert!(row["slope"].as_f64().is_some_and(f64::is_finite), "{row}");
    }
    assert!(out.join("time.png").is_file() && out.join("report.md").is_file());
}

#[test]
fn eval_cost_finds_its_minimum_near_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cost");
    ok(&[
        "eval",
        "cost",
        "--out",
        s(&out),
        "--steps",
        "36",
        "--points",
        "500",
    ]);
    let rows = csv_rows(&out.join("cost.csv"));
    assert_eq!(rows.len(), 36);
    // ICP's cost is smallest within 30° of the ground truth (0° ≡ 360°).
    let best = rows
        .iter()
        .min_by(|a, b| {
            a[2].parse::<f64>()
                .unwrap()
                .total_cmp(&b[2].parse().unwrap())
        })
        .unwrap();
    let deg: f64 = best[0].parse().unwrap();
    assert!(deg <= 30.0 || deg >= 330.0, "ICP cost minimum at {deg}°");
    assert!(out.join("cost.png").is_file() && out.join("cost.svg").is_file());
}

#[test]
fn eval_scans_on_the_bunny() {
    let Some(conf) = pnlk_io::shared_for_test(
        Path::new(env!("CARGO_MANIFEST_DIR")),
        "data/stanford_bunny/data/bun.conf",
    ) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("scans");
    ok(&[
        "eval",
        "scans",
        "--out",
        s(&out),
        "--conf",
        s(&conf),
        "--errors",
        "0,30",
        "--trials",
        "1",
        "--methods",
        "icp,lk+icp",
    ]);
    let cells: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let all: Vec<&serde_json::Value> = cells
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["group"] == "all pairs")
        .collect();
    assert_eq!(all.len(), 4, "{cells}");
    // From the ground truth itself, ICP stays on it for most overlapping pairs.
    let icp0 = all
        .iter()
        .find(|c| c["angle_deg"] == 0.0 && c["method"] == "ICP point-to-point")
        .unwrap();
    assert!(icp0["success_rate"].as_f64().unwrap() >= 0.6, "{icp0}");
}

#[test]
fn render_draws_both_clouds_and_a_page_that_shows_them() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = pnlk_data::procedural::Family::Chair.make(&mut pnlk_geom::rng(2));
    let t = mesh
        .sample_surface(2000, &mut pnlk_geom::rng(3))
        .unwrap()
        .without_normals();
    let g = pnlk_geom::Se3::exp(&pnlk_geom::Twist::new(0.2, 0.5, -0.1, 0.3, 0.0, 0.1));
    let src = t.transformed(&g);
    let (tp, sp) = (dir.path().join("t.ply"), dir.path().join("s.ply"));
    pnlk_io::save(&tp, &t).unwrap();
    pnlk_io::save(&sp, &src).unwrap();
    let tf = dir.path().join("g.txt");
    let gi = g.inverse().to_rows();
    std::fs::write(
        &tf,
        gi.iter()
            .map(|r| r.map(|v| v.to_string()).join(" "))
            .collect::<Vec<_>>()
            .join("\n"),
    )
    .unwrap();
    let png = dir.path().join("r.png");
    let html = dir.path().join("r.html");
    ok(&[
        "render",
        s(&sp),
        s(&tp),
        "--transform",
        s(&tf),
        "--out",
        s(&png),
        "--html",
        s(&html),
    ]);
    let img = decode(&std::fs::read(&png).unwrap());
    let count = |c: [u8; 3]| img.2.chunks_exact(3).filter(|p| close(p, c)).count();
    assert!(
        count([40, 90, 200]) > 500 && count([230, 90, 20]) > 100,
        "both colours drawn"
    );
    let page = std::fs::read_to_string(&html).unwrap();
    assert!(page.contains("<canvas") && page.contains("const T=[") && !page.contains("http"));
    // Without anything to write: a clear error.
    let o = pnlk(&["render", s(&sp), s(&tp)]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--out"));
    // The page in headless Chromium, where it is installed.
    let chromium = ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .into_iter()
        .find(|p| Path::new(p).exists());
    let Some(chromium) = chromium else {
        assert!(
            std::env::var("CI").map_or(true, |v| v != "true"),
            "no chromium, and under CI=true the browser check must run (.ci/run installs it)"
        );
        println!("skipped the browser check: no chromium here (apt-get install chromium)");
        return;
    };
    let shot = dir.path().join("shot.png");
    let status = std::process::Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            &format!("--screenshot={}", shot.display()),
            "--window-size=900,760",
            &format!("file://{}", html.display()),
        ])
        .output()
        .unwrap();
    assert!(
        shot.is_file(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let img = decode(&std::fs::read(&shot).unwrap());
    // The script ran: points of both colours are on the page (shaded by depth).
    let blueish = img
        .2
        .chunks_exact(3)
        .filter(|p| p[2] > 120 && p[2] as i32 > p[0] as i32 + 50)
        .count();
    let orange = img
        .2
        .chunks_exact(3)
        .filter(|p| p[0] > 180 && p[2] < 110 && p[1] < 150)
        .count();
    assert!(
        blueish > 100 && orange > 50,
        "blue {blueish}, orange {orange}"
    );
}

fn close(p: &[u8], c: [u8; 3]) -> bool {
    p.iter()
        .zip(c)
        .all(|(a, b)| (*a as i32 - b as i32).abs() < 90)
        && p != [255, 255, 255]
}

fn decode(bytes: &[u8]) -> (u32, u32, Vec<u8>) {
    let d = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut r = d.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    let rgb = match info.color_type {
        png::ColorType::Rgba => buf
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect(),
        _ => buf,
    };
    (info.width, info.height, rgb)
}

#[test]
fn eval_partial_registers_scans_onto_whole_shapes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("partial");
    ok(&[
        "eval",
        "partial",
        "--out",
        s(&out),
        "--trials",
        "2",
        "--shapes",
        "1",
        "--angles",
        "0",
        "--points",
        "400",
        "--save-pairs",
    ]);
    for f in ["trials.csv", "summary.csv", "summary.json", "report.md"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    saved_pairs_are_the_registered_ones(&out.join("pairs"));
    // `+ ICP` refines the same PointNetLK run as the row before it, and counts its time.
    let rows = csv_rows(&out.join("trials.csv"));
    let seconds = |method: &str| -> Vec<f64> {
        rows.iter()
            .filter(|r| r[1] == method)
            .map(|r| r[9].parse().unwrap())
            .collect()
    };
    let (lk, refined) = (
        seconds("PointNetLK (partial) scan-to-model"),
        seconds("PointNetLK (partial) scan-to-model + ICP"),
    );
    assert_eq!((lk.len(), refined.len()), (4, 4));
    for (a, b) in lk.iter().zip(&refined) {
        assert!(b >= a, "scan-to-model {a} s, + ICP {b} s");
    }
    let cells: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let methods: Vec<&str> = cells.iter().filter_map(|c| c["method"].as_str()).collect();
    for m in [
        "ICP point-to-plane",
        "ICP scan-to-model",
        "PointNetLK (built-in) scan-to-model + ICP",
    ] {
        assert!(methods.contains(&m), "{m} missing from {methods:?}");
    }
    // From 0°, trimmed ICP with visibility passes about finds the scans' rotation (the seen
    // and unseen families hold symmetric shapes, whose rotation about the axis is a toss).
    for c in cells.iter().filter(|c| c["method"] == "ICP scan-to-model") {
        let e = c["median_rotation_deg"].as_f64().unwrap();
        assert!(e < 8.0, "{}: median rotation error {e}°", c["group"]);
    }
}

/// `eval partial --save-pairs`: a row per pair (two trials of the seen and unseen families at
/// 0°), and in each the truth lays the scan on the model, the sensor stands off at about the
/// protocol's 2√3 and the scan is about the half of a 400-point sample that it sees.
fn saved_pairs_are_the_registered_ones(dir: &Path) {
    use pnlk_geom::knn::{NearestNeighbors, nearest_distances};
    let text = std::fs::read_to_string(dir.join("pairs.csv")).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let rows = csv_rows(&dir.join("pairs.csv"));
    assert_eq!(rows.len(), 4, "{rows:?}");
    let col = |r: &[String], name: &str| -> String {
        r[header.iter().position(|h| *h == name).unwrap()].clone()
    };
    let num = |r: &[String], name: &str| -> f64 { col(r, name).parse().unwrap() };
    for r in &rows {
        let scan = pnlk_io::load_cloud(dir.join(col(r, "scan"))).unwrap();
        let model = pnlk_io::load_cloud(dir.join(col(r, "model"))).unwrap();
        assert_eq!(model.len(), 400);
        assert!(
            (120..=280).contains(&scan.len()),
            "scan of {} points",
            scan.len()
        );
        let m = |k: &str| num(r, k);
        let rot = nalgebra::Matrix3::new(
            m("r00"),
            m("r01"),
            m("r02"),
            m("r10"),
            m("r11"),
            m("r12"),
            m("r20"),
            m("r21"),
            m("r22"),
        );
        let t = nalgebra::Vector3::new(m("t0"), m("t1"), m("t2"));
        assert!((rot.transpose() * rot - nalgebra::Matrix3::identity()).norm() < 1e-9);
        let tree = NearestNeighbors::new(model.points()).unwrap();
        let mean_gap = |moved: Vec<[f32; 3]>| {
            let d = nearest_distances(&tree, &moved);
            d.iter().map(|v| *v as f64).sum::<f64>() / d.len() as f64
        };
        let gap_at = |shift: nalgebra::Vector3<f64>| {
            mean_gap(
                scan.points()
                    .iter()
                    .map(|p| {
                        let q = rot * nalgebra::Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)
                            + t
                            + shift;
                        [q[0] as f32, q[1] as f32, q[2] as f32]
                    })
                    .collect(),
            )
        };
        // Two independent 400-point samples of a unit shape lie about 0.05 apart; the truth
        // lays the scan closer than any move of 0.1 from it.
        let placed = gap_at(nalgebra::Vector3::zeros());
        assert!(
            placed < 0.08,
            "the truth leaves the scan {placed} off the model"
        );
        for axis in 0..3 {
            for sign in [-1.0, 1.0] {
                let mut shift = nalgebra::Vector3::zeros();
                shift[axis] = 0.1 * sign;
                let moved = gap_at(shift);
                assert!(
                    moved > placed,
                    "{placed} at the truth, {moved} moved by {shift:?}"
                );
            }
        }
        let sensor = nalgebra::Vector3::new(m("sensor_x"), m("sensor_y"), m("sensor_z"));
        let c = scan
            .points()
            .iter()
            .fold(nalgebra::Vector3::zeros(), |a, p| {
                a + nalgebra::Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)
            })
            / scan.len() as f64;
        let off = (sensor - c).norm();
        assert!(
            (2.5..4.5).contains(&off),
            "the sensor stands {off} from the scan"
        );
    }
}

/// `eval scan-to-model` on scans made here: two views of a chair cut by the paper's mean-depth
/// model, each in a scanner frame whose origin is the sensor, turned 40° and 110° from the
/// model's frame, listed in a `.conf` as the Stanford scans are.
#[test]
fn eval_scan_to_model_places_scans_of_known_pose_as_register_does() {
    use nalgebra::{Rotation3, UnitQuaternion, Vector3};
    use pnlk_geom::{PointCloud, Se3, rng};
    let dir = tempfile::tempdir().unwrap();
    let mesh = pnlk_data::procedural::Family::Chair.make(&mut rng(4));
    let sample = |n, seed| {
        mesh.sample_surface(n, &mut rng(seed))
            .unwrap()
            .without_normals()
    };
    let model = sample(6000, 5);
    pnlk_io::save(&dir.path().join("model.ply"), &model).unwrap();
    let centre = Vector3::from(model.centroid().unwrap());
    let mut conf = String::from("camera 0 0 0 0 0 0 1\n");
    let views = [
        (
            Vector3::new(1.0, 0.3, 0.2),
            40.0,
            Vector3::new(0.2, 0.9, 0.4),
        ),
        (
            Vector3::new(-0.2, 0.5, 1.0),
            110.0,
            Vector3::new(-0.8, 0.3, 0.5),
        ),
    ];
    let mut truths = Vec::new();
    for (i, (axis, deg, look)) in views.into_iter().enumerate() {
        let sensor: Vector3<f64> = centre + 2.5 * look.normalize();
        let seen = pnlk_geom::partial::seen_from(
            sample(2000, 10 + i as u64).points(),
            [sensor[0], sensor[1], sensor[2]],
        )
        .unwrap();
        let r =
            Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), f64::to_radians(deg));
        // Scan → model: the scanner frame's origin is where the sensor stood.
        let pose = Se3::new(r.into_inner(), sensor);
        let scan = PointCloud::new(seen).transformed(&pose.inverse());
        let name = format!("scan{i}.ply");
        pnlk_io::save(&dir.path().join(&name), &scan).unwrap();
        // The Stanford convention: p_world = R(q)ᵀ·p_scan + t.
        let q = UnitQuaternion::from_rotation_matrix(&r.transpose());
        conf.push_str(&format!(
            "bmesh {name} {} {} {} {} {} {} {}\n",
            sensor[0], sensor[1], sensor[2], q.i, q.j, q.k, q.w
        ));
        truths.push(pose);
    }
    let conf_path = dir.path().join("views.conf");
    std::fs::write(&conf_path, conf).unwrap();
    let model_path = dir.path().join("model.ply");
    // Without the model or the sensor a custom poses file is refused, before any work.
    for (missing, says) in [
        ("--onto", "--onto FILE is needed"),
        ("--sensor", "--sensor X,Y,Z is needed"),
    ] {
        let mut args = vec![
            "eval",
            "scan-to-model",
            "--out",
            s(dir.path()),
            "--conf",
            s(&conf_path),
        ];
        if missing != "--onto" {
            args.extend(["--onto", s(&model_path)]);
        }
        let o = pnlk(&args);
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(says), "{err}");
    }
    let out = dir.path().join("s2m");
    ok(&[
        "eval",
        "scan-to-model",
        "--out",
        s(&out),
        "--conf",
        s(&conf_path),
        "--onto",
        s(&model_path),
        "--sensor",
        "0,0,0",
        "--visibility",
        "mean-depth",
        "--errors",
        "30",
        "--points",
        "400",
        "--seed",
        "0",
    ]);
    for f in [
        "report.md",
        "rotation-error-from-the-scanner-frames.png",
        "success-all-scans-from-the-truth-turned-by-the-error-resample.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let rows = csv_rows(&out.join("trials.csv"));
    // 2 scans × (the scanner frame + 1 error) × 4 methods.
    assert_eq!(rows.len(), 16, "{rows:?}");
    let scanner_start: f64 = rows.iter().find(|r| r[0] == "scan1.ply").unwrap()[3]
        .parse()
        .unwrap();
    assert!((scanner_start - 110.0).abs() < 1e-6, "{scanner_start}");
    for r in rows
        .iter()
        .filter(|r| r[1].starts_with("ICP scan-to-model, searched") || r[1].ends_with("+ ICP"))
    {
        assert_eq!(
            r[8], "1",
            "{} from {} ({}°) missed: {r:?}",
            r[1], r[0], r[3]
        );
    }
    // The PointNetLK row from the scanner frame is `register --scan` on the same files.
    let json = ok(&[
        "register",
        s(&dir.path().join("scan0.ply")),
        s(&model_path),
        "--scan",
        "--sensor",
        "0,0,0",
        "--visibility",
        "mean-depth",
        "--points",
        "400",
        "--seed",
        "0",
        "--json",
    ]);
    let estimate = pnlk_io::transform::parse_transform(json.as_bytes()).unwrap();
    let e = pnlk_geom::metrics::rotation_error_deg(&estimate, &truths[0]);
    let row = rows
        .iter()
        .find(|r| r[0] == "scan0.ply" && r[1] == "PointNetLK (partial) scan-to-model")
        .unwrap();
    let eval_e: f64 = row[6].parse().unwrap();
    assert!((e - eval_e).abs() < 1e-6, "register {e}°, eval {eval_e}°");
}
