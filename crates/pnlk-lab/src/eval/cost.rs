//! The paper's cost curve: two different shapes centred at the same point, one rotated about
//! z through 360°; PointNetLK's feature residual ‖φ(R·A) − φ(B)‖ and ICP's cost (the mean
//! squared nearest-neighbour distance) against the angle. The ground-truth orientation is 0°.

use crate::LabError;
use crate::eval::output::{EvalReport, csv, json};
use crate::plot::{Chart, Series};
use nalgebra::Vector3;
use pnlk::model::FeatureExtractor;
use pnlk_geom::knn::{NearestNeighbors, nearest_distances};
use pnlk_geom::{GeomError, PointCloud, Se3};
use serde::Serialize;

/// One angle's costs.
#[derive(Debug, Clone, Serialize)]
pub struct CostPoint {
    /// The rotation about z, degrees.
    pub angle_deg: f64,
    /// ‖φ(R·A) − φ(B)‖.
    pub feature_residual: f64,
    /// Mean squared distance from each rotated point of A to its nearest point of B.
    pub icp_cost: f64,
}

/// Costs at `steps` angles over [0°, 360°); both clouds are centred on their centroids first.
pub fn run(
    net: &dyn FeatureExtractor,
    a: &PointCloud,
    b: &PointCloud,
    steps: usize,
) -> Result<Vec<CostPoint>, GeomError> {
    let (mut a, mut b) = (a.clone(), b.clone());
    a.centre()?;
    b.centre()?;
    let fb = net.features(&[b.points()]);
    let tree = NearestNeighbors::new(b.points())?;
    (0..steps.max(1))
        .map(|i| {
            let deg = 360.0 * i as f64 / steps.max(1) as f64;
            let r = Se3::from_rotation_vector_translation(
                &Vector3::new(0.0, 0.0, deg.to_radians()),
                &Vector3::zeros(),
            );
            let moved = a.transformed(&r);
            let fa = net.features(&[moved.points()]);
            let residual = fa
                .iter()
                .zip(&fb)
                .map(|(x, y)| ((x - y) as f64).powi(2))
                .sum::<f64>()
                .sqrt();
            let d = nearest_distances(&tree, moved.points());
            let cost =
                d.iter().map(|&v| (v as f64) * (v as f64)).sum::<f64>() / d.len().max(1) as f64;
            Ok(CostPoint {
                angle_deg: deg,
                feature_residual: residual,
                icp_cost: cost,
            })
        })
        .collect()
}

/// A shape for the cost curve in the unit box: `points` sampled from a file's surface (or
/// resampled from its cloud), or, without a file, procedural chair number `instance`.
pub fn shape(
    file: Option<&std::path::Path>,
    points: usize,
    seed: u64,
    instance: u64,
) -> Result<PointCloud, LabError> {
    let mut cloud = match file {
        Some(p) => {
            let l = pnlk_io::load(p)?;
            match l.mesh() {
                Some(m) => m
                    .sample_surface(points, &mut pnlk_geom::rng(seed))?
                    .without_normals(),
                None => l.cloud.resample(points, &mut pnlk_geom::rng(seed))?,
            }
        }
        None => pnlk_data::procedural::Family::Chair
            .make(&mut pnlk_geom::rng(seed.wrapping_add(instance)))
            .sample_surface(
                points,
                &mut pnlk_geom::rng(seed.wrapping_add(10 + instance)),
            )?
            .without_normals(),
    };
    cloud.normalize_unit_box()?;
    Ok(cloud)
}

/// The cost experiment's report: `rotated` turned about z against `fixed` (`names` say what
/// each is), both costs normalised to their maximum on one chart, and where each is least.
pub fn report(
    net: &dyn FeatureExtractor,
    (rotated, fixed): (&PointCloud, &PointCloud),
    names: (&str, &str),
    steps: usize,
    (model, seed): (&str, u64),
) -> Result<EvalReport, LabError> {
    let pts = run(net, rotated, fixed, steps)?;
    let normalised = |v: Vec<f64>| -> Vec<f64> {
        let m = v.iter().cloned().fold(f64::MIN, f64::max).max(1e-300);
        v.into_iter().map(|x| x / m).collect()
    };
    let fr = normalised(pts.iter().map(|p| p.feature_residual).collect());
    let ic = normalised(pts.iter().map(|p| p.icp_cost).collect());
    let series = |name: &str, v: &[f64], dashed| Series {
        name: name.into(),
        points: pts.iter().zip(v).map(|(p, v)| (p.angle_deg, *v)).collect(),
        dashed,
    };
    let chart = Chart {
        title: "Cost against a rotation about z (different shapes, same family)".into(),
        x_label: "rotation about z (degrees)".into(),
        y_label: "cost / its maximum".into(),
        series: vec![
            series("PointNetLK feature residual", &fr, false),
            series("ICP cost (mean squared NN distance)", &ic, true),
        ],
        v_line: Some((0.0, "ground truth 0°".into())),
        y_range: Some((0.0, 1.05)),
        ..Default::default()
    };
    let argmin = |v: &[f64]| {
        let i = v
            .iter()
            .enumerate()
            .fold(0, |b, (i, x)| if *x < v[b] { i } else { b });
        pts.get(i).map_or(0.0, |p| p.angle_deg)
    };
    let results = format!(
        "minimum of the feature residual at {:.0}°, of the ICP cost at {:.0}° (ground truth 0°)",
        argmin(&fr),
        argmin(&ic)
    );
    let description = format!(
        "Shapes: {} rotated about z through 360° in {steps} steps against {}, both centred, {} points each. \
Model: {model}. Seed {seed}. pnlk {}.",
        names.0,
        names.1,
        rotated.len(),
        env!("CARGO_PKG_VERSION")
    );
    Ok(EvalReport {
        name: "cost".into(),
        description,
        results,
        files: vec![
            ("cost.csv".into(), csv("cost.csv", &pts)?),
            ("cost.json".into(), json("cost.json", &pts)?),
        ],
        charts: vec![("cost".into(), chart)],
    })
}
