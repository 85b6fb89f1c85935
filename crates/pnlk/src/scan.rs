//! Scan-to-model registration, the paper's partial-visibility protocol: a scan (what a sensor
//! saw of an object, in the sensor's frame) registered onto a model of the whole object.
//!
//! Each pass puts the sensor where the current estimate says it is in the model's frame,
//! takes the model's points it sees (the paper's mean-depth model, [`seen_from`]), moves the
//! scan one step toward them — a PointNetLK update ([`register_scan`]) or an ICP iteration
//! ([`icp_scan`]) — and composes. Visibility is taken again after every pass, until a pass
//! moves the scan by less than the tolerance or the passes run out.
//!
//! Both clouds are divided by the model's largest extent (as [`crate::register`] does), so
//! the network sees objects of about unit size; the transform is scaled back.

use crate::fit::{Fit, FitScorer};
use crate::icp::{IcpConfig, icp};
use crate::lk::{LkConfig, LkStatus, prepare_template, register_batch};
use crate::model::FeatureExtractor;
use pnlk_geom::partial::seen_from;
use pnlk_geom::{GeomError, PointCloud, Se3, rng};
use std::time::{Duration, Instant};

/// The fewest points a scan may have.
pub const MIN_SCAN_POINTS: usize = 20;

/// The most points of the scan and of the model's visible part that `register --scan` uses
/// per pass: visibility is taken again every pass, so more points cost more than they give.
pub const MAX_POINTS_PER_PASS: usize = 1000;

/// Points sampled on a mesh's surface when it is the model.
pub const MODEL_SAMPLES: usize = 10_000;

/// The model as the scan loop takes it from a file: a mesh's surface sampled at
/// [`MODEL_SAMPLES`] points (seeded), or the cloud as it is.
pub fn model_cloud(loaded: &pnlk_io::Loaded, seed: u64) -> Result<PointCloud, GeomError> {
    Ok(match loaded.mesh() {
        Some(m) => m
            .sample_surface(MODEL_SAMPLES, &mut rng(seed))?
            .without_normals(),
        None => loaded.cloud.clone(),
    })
}

/// Points per pass for a request of `points` (0: all): at most [`MAX_POINTS_PER_PASS`].
pub fn points_per_pass(points: usize) -> usize {
    if points == 0 {
        0
    } else {
        points.min(MAX_POINTS_PER_PASS)
    }
}

/// The ICP passes that refine a PointNetLK scan registration (`register --scan --refine
/// icp`): three iterations of `method` per visibility pass, the worst 20% of the pairs
/// dropped (the scan's points beyond the model's visible part).
pub fn refine_config(method: crate::icp::IcpMethod, max_distance: Option<f64>) -> IcpConfig {
    IcpConfig {
        method,
        max_iterations: 3,
        max_distance,
        trim: 0.2,
        ..IcpConfig::default()
    }
}

/// Settings of scan-to-model registration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanOptions {
    /// The sensor's position in the scan's frame (a depth camera's frame: the origin).
    pub sensor: [f64; 3],
    /// The most visibility passes.
    pub passes: usize,
    /// Stop when a pass rotates the scan by less than this (radians) and moves it by less
    /// than this times the model's size.
    pub tolerance: f64,
    /// Points of the scan and of the model's visible part used per pass (0: all).
    pub points: usize,
    /// The seed of the subsampling.
    pub seed: u64,
    /// The starting estimate, scan → model; `None`: the translation that puts the scan's
    /// centroid on the model's.
    pub init: Option<Se3>,
    /// Keep the start when it lays the scan on the model better than the result does
    /// ([`crate::fit`]).
    pub keep_start: bool,
}

impl Default for ScanOptions {
    fn default() -> Self {
        Self {
            sensor: [0.0; 3],
            passes: 30,
            tolerance: 1e-4,
            points: 1000,
            seed: 0,
            init: None,
            keep_start: true,
        }
    }
}

/// The result of scan-to-model registration, in the clouds' own units.
#[derive(Debug, Clone)]
pub struct ScanRegistration {
    /// Maps the scan onto the model.
    pub transform: Se3,
    /// Visibility passes run.
    pub passes: usize,
    /// Whether the last pass moved the scan by less than the tolerance.
    pub converged: bool,
    /// Model points the sensor sees at the estimate (of those used per pass).
    pub visible: usize,
    /// The last pass's residual: PointNetLK's feature residual, or ICP's RMSE (model units).
    pub residual: f64,
    /// How well `transform` lays the scan on the model.
    pub fit: Fit,
    /// Whether the start was kept because it scored better than the passes' result.
    pub kept_start: bool,
    /// Wall time.
    pub elapsed: Duration,
}

impl ScanRegistration {
    /// `"kept-start"`, `"converged"` or `"max-passes"`.
    pub fn status(&self) -> &'static str {
        let stopped = if self.converged {
            "converged"
        } else {
            "max-passes"
        };
        crate::fit::status(self.kept_start, stopped)
    }
}

/// Registers `scan` onto `model` with PointNetLK, `updates` updates of the loop `lk` per
/// visibility pass.
pub fn register_scan<F: FeatureExtractor + ?Sized>(
    net: &F,
    scan: &PointCloud,
    model: &PointCloud,
    (lk, updates): (&LkConfig, usize),
    opts: &ScanOptions,
) -> Result<ScanRegistration, GeomError> {
    let cfg = LkConfig {
        max_iterations: updates.max(1),
        ..*lk
    };
    passes(scan, model, opts, |visible, moved| {
        let t = prepare_template(net, visible, &cfg)?;
        let r = register_batch(net, &[(&t, moved)], &cfg)?.remove(0);
        match r.status {
            LkStatus::SingularJacobian => Err(GeomError::InvalidParameter(
                "the model's visible part gives a singular Jacobian (a line, a plane?)".into(),
            )),
            LkStatus::NonFinite => Err(GeomError::InvalidParameter(
                "the features became NaN or infinite".into(),
            )),
            _ => Ok((r.transform, r.residual)),
        }
    })
}

/// Registers `scan` onto `model` with ICP, `cfg.max_iterations` iterations per visibility
/// pass (its `max_distance` in the clouds' units).
pub fn icp_scan(
    scan: &PointCloud,
    model: &PointCloud,
    cfg: &IcpConfig,
    opts: &ScanOptions,
) -> Result<ScanRegistration, GeomError> {
    let scale = extent(model)?;
    let cfg = IcpConfig {
        max_distance: cfg.max_distance.map(|d| d / scale),
        ..*cfg
    };
    passes(scan, model, opts, |visible, moved| {
        let r = icp(
            &PointCloud::new(moved.to_vec()),
            &PointCloud::new(visible.to_vec()),
            &Se3::identity(),
            &cfg,
        )?;
        Ok((r.transform, r.rmse))
    })
}

fn extent(c: &PointCloud) -> Result<f64, GeomError> {
    c.validate()?;
    let e = c.bounding_box().map_or(0.0, |b| b.max_extent() as f64);
    if e > 0.0 && e.is_finite() {
        Ok(e)
    } else {
        Err(GeomError::ZeroExtent)
    }
}

fn scaled(c: &PointCloud, scale: f64, n: usize, seed: u64) -> Result<Vec<[f32; 3]>, GeomError> {
    let c = if n > 0 && c.len() > n {
        c.resample(n, &mut rng(seed))?
    } else {
        c.clone()
    };
    Ok(c.points()
        .iter()
        .map(|p| p.map(|v| (v as f64 / scale) as f32))
        .collect())
}

/// An error for a model with no volume: all its points near a plane or a line (the spread
/// along its thinnest axis below 10⁻⁴ of that along its widest), whose visible side and
/// pose the scan cannot fix.
fn flatness(points: &[[f32; 3]]) -> Result<(), GeomError> {
    let c = centroid(points)?;
    let mut cov = nalgebra::Matrix3::<f64>::zeros();
    for p in points {
        let d = nalgebra::Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) - c;
        cov += d * d.transpose();
    }
    let e = cov.symmetric_eigenvalues();
    let (lo, hi) = (e.min(), e.max());
    if hi > 0.0 && lo >= 1e-8 * hi {
        Ok(())
    } else {
        Err(GeomError::InvalidParameter(
            "the model is flat (its points lie on a plane or a line): a scan cannot be placed on it"
                .into(),
        ))
    }
}

fn centroid(points: &[[f32; 3]]) -> Result<nalgebra::Vector3<f64>, GeomError> {
    Ok(pnlk_geom::centroid(points)?.into())
}

/// The visibility loop; `step(visible model points, moved scan)` returns the update that
/// brings the moved scan onto them, and its residual.
fn passes(
    scan: &PointCloud,
    model: &PointCloud,
    opts: &ScanOptions,
    mut step: impl FnMut(&[[f32; 3]], &[[f32; 3]]) -> Result<(Se3, f64), GeomError>,
) -> Result<ScanRegistration, GeomError> {
    let start = Instant::now();
    scan.validate()?;
    if scan.len() < MIN_SCAN_POINTS {
        return Err(GeomError::InvalidParameter(format!(
            "the scan has {} points; scan-to-model registration needs at least {MIN_SCAN_POINTS}",
            scan.len()
        )));
    }
    if opts.sensor.iter().any(|v| !v.is_finite()) {
        return Err(GeomError::InvalidParameter(format!(
            "the sensor position {:?} is not finite",
            opts.sensor
        )));
    }
    let scale = extent(model)?;
    let scan_pts = scaled(scan, scale, opts.points, opts.seed)?;
    // The model densely (visibility halves it), the sensor in the same units.
    let model_pts = scaled(model, scale, 4 * opts.points, opts.seed.wrapping_add(1))?;
    flatness(&model_pts)?;
    let model_box = PointCloud::new(model_pts.clone())
        .bounding_box()
        .ok_or(GeomError::EmptyCloud)?;
    let sensor = opts.sensor.map(|v| v / scale);
    let mut g = match opts.init {
        Some(g) => Se3::new(g.rotation, g.translation / scale),
        None => {
            let (c, m) = (centroid(&scan_pts)?, centroid(&model_pts)?);
            Se3::from_translation(m - c)
        }
    };
    let unscaled = |g: &Se3| Se3::new(g.rotation, g.translation * scale);
    let first = unscaled(&g);
    let (mut done, mut converged, mut visible_count, mut residual) = (0, false, 0, f64::NAN);
    for pass in 0..opts.passes.max(1) {
        let at = g.apply(&nalgebra::Vector3::from(sensor));
        let inside =
            (0..3).all(|i| at[i] > model_box.min[i] as f64 && at[i] < model_box.max[i] as f64);
        if inside {
            return Err(GeomError::InvalidParameter(format!(
                "the sensor is inside the model's bounding box at the estimate (pass {}): put it \
                 where the scan was taken from, outside the object (--sensor X,Y,Z, scan frame)",
                pass + 1
            )));
        }
        let mut visible = seen_from(&model_pts, [at[0], at[1], at[2]])?;
        if visible.len() < MIN_SCAN_POINTS {
            return Err(GeomError::InvalidParameter(format!(
                "the sensor sees {} points of the model; it needs at least {MIN_SCAN_POINTS}",
                visible.len()
            )));
        }
        if opts.points > 0 && visible.len() > opts.points {
            visible = PointCloud::new(visible)
                .resample(
                    opts.points,
                    &mut rng(opts.seed.wrapping_add(2 + pass as u64)),
                )?
                .points()
                .to_vec();
        }
        let moved: Vec<[f32; 3]> = scan_pts.iter().map(|p| g.apply_f32(*p)).collect();
        let (delta, r) = step(&visible, &moved)?;
        g = delta * g;
        done = pass + 1;
        visible_count = visible.len();
        residual = r;
        if delta.angle_deg().to_radians() < opts.tolerance
            && delta.translation.norm() < opts.tolerance
        {
            converged = true;
            break;
        }
    }
    let result = unscaled(&g);
    let checked =
        FitScorer::new(scan, model, opts.seed)?.check(&result, opts.keep_start.then_some(&first));
    Ok(ScanRegistration {
        transform: checked.transform,
        fit: checked.fit,
        kept_start: checked.kept_start,
        passes: done,
        converged,
        visible: visible_count,
        residual,
        elapsed: start.elapsed(),
    })
}
