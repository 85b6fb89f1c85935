//! Registration time against the number of points: PointNetLK (10 updates), kd-tree ICP and
//! brute-force ICP (10 iterations each, early stops off), with the fitted log-log slope of
//! each (the paper's O(n) against ICP's O(n²) correspondence search).

use crate::LabError;
use crate::bench::{bench_icp, bench_pair, icp_once, median_ms, register_once};
use crate::eval::log_log_slope;
use crate::eval::output::{EvalReport, csv, json};
use crate::plot::{Chart, Series};
use pnlk::icp::IcpMethod;
use pnlk::model::FusedPointNet;
use pnlk_geom::GeomError;
use serde::Serialize;

/// Settings of the time experiment.
#[derive(Debug, Clone)]
pub struct TimeConfig {
    /// Point counts.
    pub sizes: Vec<usize>,
    /// Brute-force ICP only up to this many points (it is quadratic).
    pub max_brute_force: usize,
    /// Timings per size (the median is kept).
    pub repeats: usize,
}

impl Default for TimeConfig {
    fn default() -> Self {
        Self {
            sizes: vec![
                500, 1000, 2000, 5000, 10_000, 20_000, 50_000, 100_000, 200_000, 500_000, 1_000_000,
            ],
            max_brute_force: 20_000,
            repeats: 3,
        }
    }
}

/// One method's timings and slope.
#[derive(Debug, Clone, Serialize)]
pub struct TimeCurve {
    /// The method.
    pub method: String,
    /// (points, milliseconds).
    pub points: Vec<(usize, f64)>,
    /// The fitted exponent of time ∝ nᵏ.
    pub slope: Option<f64>,
}

/// The fewest points a timed cloud may have.
pub const MIN_POINTS: usize = 16;

/// Times every method at every size; `tick(method, n, ms)` after each measurement. Sizes
/// below [`MIN_POINTS`], or none at all, are an error.
pub fn run(
    net: &FusedPointNet,
    cfg: &TimeConfig,
    mut tick: impl FnMut(&str, usize, f64),
) -> Result<Vec<TimeCurve>, GeomError> {
    if cfg.sizes.is_empty() || cfg.sizes.iter().any(|&n| n < MIN_POINTS) {
        return Err(GeomError::InvalidParameter(format!(
            "the sizes must be given, each at least {MIN_POINTS} points (got {:?})",
            cfg.sizes
        )));
    }
    let mut curves = vec![
        TimeCurve {
            method: "PointNetLK".into(),
            points: vec![],
            slope: None,
        },
        TimeCurve {
            method: "ICP (kd-tree)".into(),
            points: vec![],
            slope: None,
        },
        TimeCurve {
            method: "ICP (brute force)".into(),
            points: vec![],
            slope: None,
        },
    ];
    let kd = bench_icp(IcpMethod::PointToPoint, false, 10);
    let brute = bench_icp(IcpMethod::PointToPoint, true, 10);
    for &n in &cfg.sizes {
        let (source, template) = bench_pair(n, 7);
        let reps = if n >= 200_000 { 1 } else { cfg.repeats };
        let ms = median_ms(reps, || register_once(net, &source, &template));
        tick(&curves[0].method, n, ms);
        curves[0].points.push((n, ms));
        let ms = median_ms(reps, || icp_once(&source, &template, &kd));
        tick(&curves[1].method, n, ms);
        curves[1].points.push((n, ms));
        if n <= cfg.max_brute_force {
            let ms = median_ms(reps.min(2), || icp_once(&source, &template, &brute));
            tick(&curves[2].method, n, ms);
            curves[2].points.push((n, ms));
        }
    }
    for c in &mut curves {
        // The slope over the upper half of the sizes, where fixed costs no longer dominate.
        let upper: Vec<(f64, f64)> = c.points[c.points.len() / 2..]
            .iter()
            .map(|&(n, ms)| (n as f64, ms))
            .collect();
        c.slope = log_log_slope(&upper).map(|s| s.0);
    }
    Ok(curves)
}

/// One row of `times.csv`.
#[derive(Serialize)]
struct TimeRow<'a> {
    method: &'a str,
    points: usize,
    milliseconds: f64,
}

/// The time experiment's report: the curves as CSV and JSON, a log-log chart and a table of
/// slopes. `tick(method, n, ms)` after each measurement.
pub fn report(
    net: &FusedPointNet,
    cfg: &TimeConfig,
    tick: impl FnMut(&str, usize, f64),
) -> Result<EvalReport, LabError> {
    let curves = run(net, cfg, tick)?;
    let slope = |c: &TimeCurve| c.slope.map_or("–".into(), |s| format!("{s:.2}"));
    let rows = curves.iter().flat_map(|c| {
        c.points.iter().map(|&(points, milliseconds)| TimeRow {
            method: &c.method,
            points,
            milliseconds,
        })
    });
    let chart = Chart {
        title: "Registration time (10 iterations)".into(),
        x_label: "points per cloud".into(),
        y_label: "time (ms)".into(),
        series: curves
            .iter()
            .map(|c| Series {
                name: format!("{} (slope {})", c.method, slope(c)),
                points: c.points.iter().map(|&(n, ms)| (n as f64, ms)).collect(),
                dashed: c.method.contains("ICP"),
            })
            .collect(),
        log_x: true,
        log_y: true,
        ..Default::default()
    };
    let mut table = String::from(
        "| method | slope (log-log, upper half of sizes) | time at each size (ms) |\n|---|---|---|\n",
    );
    for c in &curves {
        let times: Vec<String> = c
            .points
            .iter()
            .map(|(n, ms)| format!("{n}: {ms:.1}"))
            .collect();
        table.push_str(&format!(
            "| {} | {} | {} |\n",
            c.method,
            slope(c),
            times.join(", ")
        ));
    }
    let description = format!(
        "One pair per size (an asymmetric shape and a copy moved by 30°); PointNetLK: the Jacobian plus 10 plain updates \
(the reference's loop), no early stop; ICP point-to-point: 10 iterations, no early stop, kd-tree or brute-force correspondences. Medians of {} runs \
(one above 200 000 points), {} threads. pnlk {}.",
        cfg.repeats,
        rayon::current_num_threads(),
        env!("CARGO_PKG_VERSION")
    );
    Ok(EvalReport {
        name: "time".into(),
        description,
        results: table,
        files: vec![
            ("times.csv".into(), csv("times.csv", rows)?),
            ("times.json".into(), json("times.json", &curves)?),
        ],
        charts: vec![("time".into(), chart)],
    })
}

impl TimeConfig {
    /// The measurements [`run`] makes (each size: PointNetLK, kd-tree ICP, and brute-force
    /// ICP up to its limit).
    pub fn measurement_count(&self) -> usize {
        2 * self.sizes.len()
            + self
                .sizes
                .iter()
                .filter(|&&n| n <= self.max_brute_force)
                .count()
    }
}
