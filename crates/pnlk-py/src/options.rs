//! Settings from Python keyword arguments (passed as one dict) to the core's typed settings,
//! with a `ValueError` naming the argument for a value it cannot take.

use crate::errors;
use pnlk::icp::{IcpConfig, IcpMethod};
use pnlk::lk::{Directions, FeatureWeights, JacobianKind, LkConfig, StepRule};
use pnlk::overlap::OverlapMode;
use pnlk::register::{REFINE_POINTS, RegisterOptions};
use pnlk::scan::ScanOptions;
use pnlk::search::{SearchConfig, SearchMode};
use pnlk_geom::Se3;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::str::FromStr;

/// A setting's value from its spelling, or an error listing the spellings it takes.
fn spelled<T: FromStr + strum::VariantNames>(name: &str, value: &str) -> PyResult<T> {
    value.parse().map_err(|_| {
        errors::setting(
            name,
            format!("{value:?} is not one of {}", T::VARIANTS.join(", ")),
        )
    })
}

/// `pnlk.register`'s keyword arguments.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct RegisterArgs {
    pub points: usize,
    pub seed: u64,
    pub keep_start: bool,
    pub overlap: String,
    pub search: String,
    pub search_grid: usize,
    pub max_iter: usize,
    pub xtol: f64,
    pub delta: f64,
    pub jacobian: String,
    pub lk_steps: String,
    pub lk_weights: String,
    pub lk_directions: String,
    pub lk_frames: usize,
    pub trajectory: bool,
    pub refine: Option<String>,
    pub refine_method: String,
    pub refine_max_iter: usize,
    pub refine_max_distance: Option<f64>,
    pub refine_points: usize,
    pub scan: bool,
    pub sensor: [f64; 3],
    pub passes: usize,
    pub visibility: String,
    pub skip_invalid: bool,
}

impl RegisterArgs {
    /// The loop (`pnlk register`'s flags of the same names).
    pub fn lk_config(&self) -> PyResult<LkConfig> {
        let most = pnlk::register::MAX_FRAMES;
        if !(1..=most).contains(&self.lk_frames) {
            return Err(errors::setting(
                "lk_frames",
                format!("{} frames: it takes 1 to {most}", self.lk_frames),
            ));
        }
        Ok(LkConfig {
            max_iterations: self.max_iter,
            xtol: self.xtol,
            delta: self.delta,
            jacobian: spelled::<JacobianKind>("jacobian", &self.jacobian)?,
            steps: spelled::<StepRule>("lk_steps", &self.lk_steps)?,
            weights: spelled::<FeatureWeights>("lk_weights", &self.lk_weights)?,
            directions: spelled::<Directions>("lk_directions", &self.lk_directions)?,
            frames: self.lk_frames,
            record_trajectory: self.trajectory,
        })
    }

    /// The registration's settings.
    pub fn register_options(&self) -> PyResult<RegisterOptions> {
        Ok(RegisterOptions {
            lk: self.lk_config()?,
            points: self.points,
            seed: self.seed,
            keep_start: self.keep_start,
            overlap: spelled::<OverlapMode>("overlap", &self.overlap)?,
            search: self.search_config()?,
        })
    }

    /// The orientation search (`--search`, `--search-grid`).
    pub fn search_config(&self) -> PyResult<SearchConfig> {
        let cfg = SearchConfig {
            mode: spelled::<SearchMode>("search", &self.search)?,
            grid: self.search_grid,
            ..SearchConfig::default()
        };
        cfg.validate()
            .map_err(|e| errors::setting("search_grid", e))?;
        Ok(cfg)
    }

    /// The refinement's ICP method.
    pub fn refine_method(&self) -> PyResult<IcpMethod> {
        spelled("refine_method", &self.refine_method)
    }

    /// The refinement's ICP, `None` without `refine`.
    pub fn refine_config(&self) -> PyResult<Option<IcpConfig>> {
        match self.refine.as_deref() {
            None => Ok(None),
            Some("icp") => Ok(Some(IcpConfig {
                method: self.refine_method()?,
                max_iterations: self.refine_max_iter,
                max_distance: self.refine_max_distance,
                ..IcpConfig::default()
            })),
            Some(other) => Err(errors::setting(
                "refine",
                format!("{other:?} is not a refinement (None or \"icp\")"),
            )),
        }
    }

    /// Scan-to-model settings, `points` per pass.
    pub fn scan_options(&self, points: usize) -> PyResult<ScanOptions> {
        if self.sensor.iter().any(|v| !v.is_finite()) {
            return Err(errors::setting("sensor", "NaN or infinite coordinates"));
        }
        Ok(ScanOptions {
            sensor: self.sensor,
            passes: self.passes,
            points,
            seed: self.seed,
            keep_start: self.keep_start,
            search: spelled::<SearchMode>("search", &self.search)?,
            visibility: spelled::<pnlk::scan::Visibility>("visibility", &self.visibility)?,
            ..ScanOptions::default()
        })
    }
}

/// `pnlk.icp`'s keyword arguments.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct IcpArgs {
    pub method: String,
    pub init: Option<[[f64; 4]; 4]>,
    pub max_distance: Option<f64>,
    pub max_iter: usize,
    pub trim: f64,
    pub tolerance: f64,
    pub brute_force: bool,
    pub skip_invalid: bool,
    pub scan: bool,
    pub sensor: [f64; 3],
    pub passes: usize,
    pub points: usize,
    pub visibility: String,
    pub search: String,
    pub keep_start: bool,
}

impl IcpArgs {
    /// The settings of scan-to-model ICP (`scan=True`) from `init`, as `pnlk icp --scan`
    /// takes them; `search` other than "off" is refused without `scan`.
    pub fn scan_options(&self, init: Option<Se3>) -> PyResult<Option<ScanOptions>> {
        let search = spelled::<SearchMode>("search", &self.search)?;
        if !self.scan {
            if search != SearchMode::Off {
                return Err(errors::setting(
                    "search",
                    "turned starts apply to scan-to-model ICP only (scan=True); \
                     pnlk.register searches two whole clouds",
                ));
            }
            return Ok(None);
        }
        if self.sensor.iter().any(|v| !v.is_finite()) {
            return Err(errors::setting("sensor", "NaN or infinite coordinates"));
        }
        Ok(Some(ScanOptions {
            sensor: self.sensor,
            passes: self.passes,
            points: self.points,
            init,
            keep_start: self.keep_start,
            search,
            visibility: spelled::<pnlk::scan::Visibility>("visibility", &self.visibility)?,
            ..ScanOptions::default()
        }))
    }

    /// The ICP settings and the start.
    pub fn config(&self) -> PyResult<(IcpConfig, Se3)> {
        let init = match &self.init {
            None => Se3::identity(),
            Some(rows) => {
                let m = nalgebra::Matrix4::from_fn(|r, c| rows[r][c]);
                Se3::from_matrix(&m).map_err(|e| errors::setting("init", e))?
            }
        };
        let cfg = IcpConfig {
            method: spelled("method", &self.method)?,
            max_iterations: self.max_iter,
            tolerance: self.tolerance,
            max_distance: self.max_distance,
            trim: self.trim,
            brute_force: self.brute_force,
            ..IcpConfig::default()
        };
        Ok((cfg, init))
    }
}

/// The defaults: the core's, and the CLI's where the CLI sets one.
pub fn defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let r = RegisterOptions::default();
    let icp = IcpConfig::default();
    let scan = ScanOptions::default();
    let d = PyDict::new(py);
    d.set_item("points", r.points)?;
    d.set_item("seed", r.seed)?;
    d.set_item("overlap", r.overlap.to_string())?;
    d.set_item("search", r.search.mode.to_string())?;
    d.set_item("search_grid", r.search.grid)?;
    d.set_item("max_iter", r.lk.max_iterations)?;
    d.set_item("xtol", r.lk.xtol)?;
    d.set_item("delta", r.lk.delta)?;
    d.set_item("jacobian", r.lk.jacobian.to_string())?;
    d.set_item("lk_steps", r.lk.steps.to_string())?;
    d.set_item("lk_weights", r.lk.weights.to_string())?;
    d.set_item("lk_directions", r.lk.directions.to_string())?;
    d.set_item("lk_frames", r.lk.frames)?;
    d.set_item("refine_method", IcpMethod::PointToPlane.to_string())?;
    d.set_item("refine_max_iter", icp.max_iterations)?;
    d.set_item("refine_points", REFINE_POINTS)?;
    d.set_item("passes", scan.passes)?;
    d.set_item("visibility", scan.visibility.to_string())?;
    d.set_item("icp_max_iter", icp.max_iterations)?;
    d.set_item("icp_tolerance", icp.tolerance)?;
    d.set_item("icp_trim", icp.trim)?;
    d.set_item("scan_points", scan.points)?;
    Ok(d)
}
