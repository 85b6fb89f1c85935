//! The paper's experiments as data: each trial is a [`Trial`]; [`summarise`] groups them;
//! [`output`] writes CSV, JSON, plots and a Markdown report.
//!
//! - [`angle`]: success and errors against the initial angle (and, with noise, [`angle`] too).
//! - [`time`]: registration time against the number of points, with fitted log-log slopes.
//! - [`cost`]: the feature residual and the ICP cost against a rotation about z.
//! - [`scans`]: real scans with ground-truth poses.
//! - [`scan_to_model`]: real scans with ground-truth poses onto a whole model.
//! - [`partial`]: a partial view onto the whole shape (the paper's Section 4.3).
//! - [`views`]: two partial views of one shape, scan to scan.

pub mod angle;
pub mod cost;
pub mod methods;
pub mod output;
pub mod partial;
pub mod scan_to_model;
pub mod scans;
pub mod symmetry;
pub mod time;
pub mod views;

use nalgebra::Matrix3;
use pnlk_geom::Se3;
use pnlk_geom::metrics::{ADD_S_SUCCESS, PoseError, Summary};
use serde::Serialize;
use strum::{Display, EnumString, VariantNames};

/// How a source is made from a template.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Display, EnumString, VariantNames)]
#[serde(rename_all = "lowercase")]
#[strum(serialize_all = "lowercase")]
pub enum Protocol {
    /// The references' protocol: the source is the template's own points, moved.
    Exact,
    /// The honest one: the source is an independent sample of the same surface.
    Resample,
}

/// What a report states about a run beside its results.
#[derive(Debug, Clone)]
pub struct RunInfo {
    /// Success: rotation error below `.0` degrees and translation error below `.1`.
    pub thresholds: (f64, f64),
    /// The model's name: "built-in" or its file.
    pub model: String,
    /// PointNetLK's loop (its departures from the references are reported).
    pub lk: pnlk::lk::LkConfig,
}

/// One registration with its ground truth.
#[derive(Debug, Clone)]
pub struct Trial {
    /// The data group (seen/unseen categories, a file, a scan pair).
    pub group: String,
    /// The method's name.
    pub method: String,
    /// How the source was made.
    pub protocol: Protocol,
    /// The initial rotation angle, degrees.
    pub angle_deg: f64,
    /// The source's noise standard deviation.
    pub noise: f64,
    /// The trial's index within its cell.
    pub index: usize,
    /// The estimate, source → template.
    pub estimate: Se3,
    /// The truth, source → template.
    pub truth: Se3,
    /// Registration wall time in seconds.
    pub seconds: f64,
    /// The estimate's geometric confidence ([`pnlk::fit`]), where the experiment measures it.
    pub confidence: Option<f64>,
    /// The symmetry-aware error ADD-S ([`pnlk_geom::metrics::add_s`]) as a share of the
    /// template's largest extent, where the experiment measures it.
    pub add_s: Option<f64>,
    /// Whether the shape has a rotational symmetry ([`symmetry::self_symmetry`]), where the
    /// experiment knows the shape.
    pub symmetric: Option<bool>,
}

impl Trial {
    /// The pose error.
    pub fn error(&self) -> PoseError {
        PoseError::between(&self.estimate, &self.truth)
    }

    /// Success by ADD-S (below [`ADD_S_SUCCESS`]), where it was measured.
    pub fn add_s_success(&self) -> Option<bool> {
        self.add_s.map(|v| v < ADD_S_SUCCESS)
    }

    /// Success as global registration is judged: by ADD-S where the shape is symmetric, else
    /// by the rotation and translation thresholds; where symmetry and ADD-S were measured.
    pub fn symmetry_aware_success(&self, thresholds: (f64, f64)) -> Option<bool> {
        match self.symmetric? {
            true => self.add_s_success(),
            false => Some(self.error().within(thresholds.0, thresholds.1)),
        }
    }
}

/// ADD-S of `estimate` against `truth` over the `source` points, as a share of `template`'s
/// largest extent: against `reference` (a denser sample of the source's surface, in the
/// source's frame) where given, else against the source's own points.
pub fn relative_add_s(
    (source, reference): (&pnlk_geom::PointCloud, Option<&pnlk_geom::PointCloud>),
    template: &pnlk_geom::PointCloud,
    estimate: &Se3,
    truth: &Se3,
) -> Result<f64, pnlk_geom::GeomError> {
    let extent = template
        .bounding_box()
        .map_or(0.0, |b| b.max_extent() as f64);
    if extent <= 0.0 || !extent.is_finite() {
        return Err(pnlk_geom::GeomError::ZeroExtent);
    }
    // Every k-th point (at most about 2000) keeps it cheap on dense clouds.
    let pts = source.points();
    let step = pts.len().div_ceil(2000).max(1);
    let subset: Vec<[f32; 3]> = pts.iter().step_by(step).copied().collect();
    let reference = reference.map_or(pts, |r| r.points());
    Ok(pnlk_geom::metrics::add_s_to(&subset, reference, estimate, truth)? / extent)
}

/// ADD-S of an object's pose where the source is a partial view of it: the whole `model`
/// (template frame) placed in the source's frame by the inverse of `estimate` (source →
/// template), against its `dense` sample placed by the inverse of `truth`, as a share of the
/// model's largest extent. On the view's own points a half-bottle turned about its axis lands
/// on the other half and scores as a miss, though the sensor sees the same thing; on the
/// whole object only the object's own symmetries are forgiven.
pub fn object_add_s(
    model: &pnlk_geom::PointCloud,
    dense: &pnlk_geom::PointCloud,
    estimate: &Se3,
    truth: &Se3,
) -> Result<f64, pnlk_geom::GeomError> {
    relative_add_s(
        (model, Some(dense)),
        model,
        &estimate.inverse(),
        &truth.inverse(),
    )
}

/// ZYX Euler angles (roll x, pitch y, yaw z) of a rotation, degrees.
pub fn euler_deg(r: &Matrix3<f64>) -> [f64; 3] {
    let pitch = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    let roll = r[(2, 1)].atan2(r[(2, 2)]);
    let yaw = r[(1, 0)].atan2(r[(0, 0)]);
    [roll.to_degrees(), pitch.to_degrees(), yaw.to_degrees()]
}

fn wrap_deg(d: f64) -> f64 {
    (d + 180.0).rem_euclid(360.0) - 180.0
}

/// A cell of trials summarised: the paper's success rate and errors, and Revisited's Euler
/// angle RMSE and MAE.
#[derive(Debug, Clone, Serialize)]
pub struct CellSummary {
    /// The data group.
    pub group: String,
    /// The method.
    pub method: String,
    /// The protocol.
    pub protocol: Protocol,
    /// The initial angle, degrees.
    pub angle_deg: f64,
    /// The noise.
    pub noise: f64,
    /// Trials.
    pub count: usize,
    /// Success rate at the thresholds.
    pub success_rate: f64,
    /// Rotation error (degrees): mean and median.
    pub mean_rotation_deg: f64,
    pub median_rotation_deg: f64,
    /// Translation error: mean and median.
    pub mean_translation: f64,
    pub median_translation: f64,
    /// Euler-angle error (degrees) RMSE and MAE over the three angles and all trials.
    pub euler_rmse_deg: f64,
    pub euler_mae_deg: f64,
    /// Translation RMSE and MAE per component.
    pub translation_rmse: f64,
    pub translation_mae: f64,
    /// Mean registration time, seconds.
    pub mean_seconds: f64,
    /// Success rate by ADD-S below [`ADD_S_SUCCESS`] of the template's extent, and the
    /// median ADD-S (as that share), where measured.
    pub add_s_success_rate: Option<f64>,
    pub median_add_s: Option<f64>,
    /// Success with symmetric shapes judged by ADD-S and the others by the thresholds
    /// ([`Trial::symmetry_aware_success`]), and the symmetric shapes' share of the trials,
    /// where measured.
    pub symmetry_aware_success_rate: Option<f64>,
    pub symmetric_share: Option<f64>,
}

/// Summarises trials per (group, method, protocol, angle, noise), in first-seen order;
/// `thresholds` = (degrees, translation).
pub fn summarise(trials: &[Trial], thresholds: (f64, f64)) -> Vec<CellSummary> {
    let mut keys: Vec<(String, String, Protocol, u64, u64)> = Vec::new();
    for t in trials {
        let k = (
            t.group.clone(),
            t.method.clone(),
            t.protocol,
            t.angle_deg.to_bits(),
            t.noise.to_bits(),
        );
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    keys.into_iter()
        .map(|k| {
            let cell: Vec<&Trial> = trials
                .iter()
                .filter(|t| {
                    t.group == k.0
                        && t.method == k.1
                        && t.protocol == k.2
                        && t.angle_deg.to_bits() == k.3
                        && t.noise.to_bits() == k.4
                })
                .collect();
            let errs: Vec<PoseError> = cell.iter().map(|t| t.error()).collect();
            let summary = Summary::of(&errs, thresholds);
            let n = cell.len().max(1) as f64;
            let add_s: Option<Vec<f64>> = cell.iter().map(|t| t.add_s).collect();
            let aware: Option<Vec<bool>> = cell
                .iter()
                .map(|t| t.symmetry_aware_success(thresholds))
                .collect();
            let symmetric: Option<Vec<bool>> = cell.iter().map(|t| t.symmetric).collect();
            let share = |v: Vec<bool>| v.iter().filter(|&&x| x).count() as f64 / n;
            let (mut e2, mut e1, mut t2, mut t1) = (0.0, 0.0, 0.0, 0.0);
            for t in &cell {
                let a = euler_deg(&t.estimate.rotation);
                let b = euler_deg(&t.truth.rotation);
                for i in 0..3 {
                    let d = wrap_deg(a[i] - b[i]);
                    e2 += d * d;
                    e1 += d.abs();
                    let dt = t.estimate.translation[i] - t.truth.translation[i];
                    t2 += dt * dt;
                    t1 += dt.abs();
                }
            }
            CellSummary {
                group: k.0,
                method: k.1,
                protocol: k.2,
                angle_deg: f64::from_bits(k.3),
                noise: f64::from_bits(k.4),
                count: summary.count,
                success_rate: summary.success_rate,
                mean_rotation_deg: summary.mean_rotation_deg,
                median_rotation_deg: summary.median_rotation_deg,
                mean_translation: summary.mean_translation,
                median_translation: summary.median_translation,
                euler_rmse_deg: (e2 / (3.0 * n)).sqrt(),
                euler_mae_deg: e1 / (3.0 * n),
                translation_rmse: (t2 / (3.0 * n)).sqrt(),
                translation_mae: t1 / (3.0 * n),
                mean_seconds: cell.iter().map(|t| t.seconds).sum::<f64>() / n,
                add_s_success_rate: add_s
                    .as_ref()
                    .map(|v| v.iter().filter(|&&x| x < ADD_S_SUCCESS).count() as f64 / n),
                median_add_s: add_s.as_ref().map(|v| pnlk_geom::metrics::median(v)),
                symmetry_aware_success_rate: aware.map(share),
                symmetric_share: symmetric.map(share),
            }
        })
        .collect()
}

/// Least-squares slope and intercept of `log10 y` against `log10 x`.
pub fn log_log_slope(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let p: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .map(|(x, y)| (x.log10(), y.log10()))
        .collect();
    if p.len() < 2 {
        return None;
    }
    let n = p.len() as f64;
    let (mx, my) = (
        p.iter().map(|q| q.0).sum::<f64>() / n,
        p.iter().map(|q| q.1).sum::<f64>() / n,
    );
    let sxx: f64 = p.iter().map(|q| (q.0 - mx).powi(2)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let sxy: f64 = p.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum();
    let slope = sxy / sxx;
    Some((slope, my - slope * mx))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn euler_angles_of_known_rotations() {
        let r = Se3::from_rotation_vector_translation(
            &Vector3::new(0.0, 0.0, 30f64.to_radians()),
            &Vector3::zeros(),
        );
        let e = euler_deg(&r.rotation);
        assert!((e[2] - 30.0).abs() < 1e-9 && e[0].abs() < 1e-9 && e[1].abs() < 1e-9);
        let r = Se3::from_rotation_vector_translation(
            &Vector3::new(20f64.to_radians(), 0.0, 0.0),
            &Vector3::zeros(),
        );
        assert!((euler_deg(&r.rotation)[0] - 20.0).abs() < 1e-9);
    }

    #[test]
    fn summaries_match_hand_computed_values() {
        let truth = Se3::identity();
        let mk = |deg: f64, t: f64| Trial {
            group: "g".into(),
            method: "m".into(),
            protocol: Protocol::Resample,
            angle_deg: 30.0,
            noise: 0.0,
            index: 0,
            estimate: Se3::from_rotation_vector_translation(
                &Vector3::new(0.0, 0.0, deg.to_radians()),
                &Vector3::new(t, 0.0, 0.0),
            ),
            truth,
            seconds: 0.5,
            confidence: None,
            add_s: Some(deg / 100.0),
            symmetric: Some(false),
        };
        let s = summarise(
            &[mk(1.0, 0.0), mk(3.0, 0.005), mk(10.0, 0.0), mk(2.0, 0.02)],
            (5.0, 0.01),
        );
        assert_eq!(s.len(), 1);
        let c = &s[0];
        assert_eq!(c.count, 4);
        assert!((c.success_rate - 0.5).abs() < 1e-12);
        assert!((c.median_rotation_deg - 2.5).abs() < 1e-9);
        assert!((c.mean_rotation_deg - 4.0).abs() < 1e-9);
        // Euler: only yaw differs: RMSE = √((1+9+100+4)/12).
        assert!((c.euler_rmse_deg - (114.0f64 / 12.0).sqrt()).abs() < 1e-9);
        assert!((c.euler_mae_deg - 16.0 / 12.0).abs() < 1e-9);
        assert!((c.mean_seconds - 0.5).abs() < 1e-12);
        // ADD-S 0.01, 0.03, 0.1, 0.02: one below 0.02; median 0.025.
        assert!((c.add_s_success_rate.unwrap() - 0.25).abs() < 1e-12);
        assert!((c.median_add_s.unwrap() - 0.025).abs() < 1e-12);
        // All asymmetric: as the thresholds.
        assert!((c.symmetry_aware_success_rate.unwrap() - 0.5).abs() < 1e-12);
        assert_eq!(c.symmetric_share, Some(0.0));
        // Three symmetric: judged by ADD-S (0.01 passes, 0.1 fails, 0.015 passes though the
        // translation misses); the fourth by the thresholds (passes).
        let mut trials = [mk(1.0, 0.0), mk(3.0, 0.005), mk(10.0, 0.0), mk(2.0, 0.02)];
        trials[3].add_s = Some(0.015);
        for i in [0, 2, 3] {
            trials[i].symmetric = Some(true);
        }
        let c = &summarise(&trials, (5.0, 0.01))[0];
        assert!((c.success_rate - 0.5).abs() < 1e-12);
        assert!((c.symmetry_aware_success_rate.unwrap() - 0.75).abs() < 1e-12);
        assert!((c.symmetric_share.unwrap() - 0.75).abs() < 1e-12);
        // Unknown symmetry: not measured.
        trials[1].symmetric = None;
        assert_eq!(
            summarise(&trials, (5.0, 0.01))[0].symmetry_aware_success_rate,
            None
        );
    }

    #[test]
    fn slopes_of_power_laws() {
        let lin: Vec<(f64, f64)> = [1e3, 1e4, 1e5].iter().map(|&n| (n, 2e-3 * n)).collect();
        assert!((log_log_slope(&lin).unwrap().0 - 1.0).abs() < 1e-9);
        let quad: Vec<(f64, f64)> = [1e2, 1e3, 1e4].iter().map(|&n| (n, 5.0 * n * n)).collect();
        assert!((log_log_slope(&quad).unwrap().0 - 2.0).abs() < 1e-9);
        assert!(log_log_slope(&[(1.0, 1.0)]).is_none());
    }
}
