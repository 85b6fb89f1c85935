//! `pnlk._pnlk`: the Rust side of the Python package `pnlk`.
//!
//! A thin layer over the core crate: it turns Python values into clouds and settings, calls
//! the same library functions as the `pnlk` command line (so the transforms are the CLI's),
//! releases the GIL while they run, and returns plain dicts that `pnlk/__init__.py` turns
//! into result classes with NumPy arrays. Clouds cross as little-endian `float32` bytes
//! (N×3, what NumPy's `tobytes()` gives) or as file paths: no NumPy C API is needed, so one
//! abi3 wheel serves every CPython from 3.9.

mod cloud;
mod errors;
mod model;
mod options;

use cloud::CloudArg;
use model::Model;
use options::{IcpArgs, RegisterArgs};
use pnlk::icp::IcpConfig;
use pnlk::register::{RegisterOptions, Registration, refine, register_many};
use pnlk_geom::PointCloud;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A registration's fields as the CLI's JSON names them.
fn registration_dict<'py>(
    py: Python<'py>,
    r: &Registration,
    trajectory: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("transform", r.transform.to_rows())?;
    d.set_item("iterations", r.lk.iterations)?;
    d.set_item("converged", r.lk.converged)?;
    d.set_item("status", r.status())?;
    d.set_item("residual", r.lk.residual)?;
    d.set_item("elapsed_ms", r.elapsed.as_secs_f64() * 1e3)?;
    d.set_item("scale", r.scale)?;
    fit_items(&d, &r.fit)?;
    if let Some(o) = &r.overlap {
        let od = PyDict::new(py);
        od.set_item("from", r.overlap_start())?;
        od.set_item("confidence", o.fit.confidence)?;
        od.set_item("iterations", o.icp.iterations)?;
        od.set_item("converged", o.icp.converged)?;
        od.set_item("elapsed_ms", o.elapsed.as_secs_f64() * 1e3)?;
        d.set_item("overlap", od)?;
    }
    if let Some(s) = &r.search {
        let sd = PyDict::new(py);
        sd.set_item("won", s.won)?;
        sd.set_item("hypotheses", s.outcome.hypotheses)?;
        sd.set_item("hypothesis", s.outcome.hypothesis)?;
        sd.set_item("confidence", s.outcome.fit.confidence)?;
        sd.set_item("elapsed_ms", s.outcome.elapsed.as_secs_f64() * 1e3)?;
        d.set_item("search", sd)?;
    }
    if trajectory {
        let rows: Vec<_> = r.lk.trajectory.iter().map(|g| g.to_rows()).collect();
        d.set_item("trajectory", rows)?;
    }
    Ok(d)
}

/// The confidence and the figures it is made of.
fn fit_items(d: &Bound<'_, PyDict>, fit: &pnlk::fit::Fit) -> PyResult<()> {
    d.set_item("confidence", fit.confidence)?;
    d.set_item("inlier_fraction", fit.inlier_fraction)?;
    d.set_item("trimmed_distance", fit.trimmed_distance)
}

/// An ICP result's fields, `checked` against its start (as `pnlk icp` prints them).
fn icp_dict<'py>(
    py: Python<'py>,
    r: &pnlk::icp::IcpResult,
    checked: &pnlk::fit::Checked,
    method: pnlk::icp::IcpMethod,
    elapsed: std::time::Duration,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("transform", checked.transform.to_rows())?;
    d.set_item("iterations", r.iterations)?;
    d.set_item("converged", r.converged)?;
    d.set_item("status", r.status(checked.kept_start))?;
    fit_items(&d, &checked.fit)?;
    d.set_item("residual", r.rmse)?;
    d.set_item("elapsed_ms", elapsed.as_secs_f64() * 1e3)?;
    d.set_item("rmse", r.rmse)?;
    d.set_item("fitness", r.fitness)?;
    d.set_item("method", method.to_string())?;
    Ok(d)
}

fn scan_dict<'py>(
    py: Python<'py>,
    r: &pnlk::scan::ScanRegistration,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("transform", r.transform.to_rows())?;
    d.set_item("passes", r.passes)?;
    d.set_item("converged", r.converged)?;
    d.set_item("visible", r.visible)?;
    d.set_item("residual", r.residual)?;
    d.set_item("elapsed_ms", r.elapsed.as_secs_f64() * 1e3)?;
    d.set_item("status", r.status())?;
    d.set_item("searched", r.searched)?;
    fit_items(&d, &r.fit)?;
    Ok(d)
}

/// The refinement (when asked for) and the dict of a registration made.
fn finish<'py>(
    py: Python<'py>,
    coarse: Registration,
    source: &PointCloud,
    template: &PointCloud,
    a: &RegisterArgs,
    (opts, refine_cfg): (&RegisterOptions, Option<&IcpConfig>),
) -> PyResult<Bound<'py, PyDict>> {
    let Some(cfg) = refine_cfg else {
        return registration_dict(py, &coarse, a.trajectory);
    };
    let refined = py
        .detach(|| refine(coarse, source, template, opts, cfg, a.refine_points))
        .map_err(errors::geom)?;
    let lk = registration_dict(py, &refined.coarse, a.trajectory)?;
    // ICP's own start is the coarse transform: "kept-start" where that scored better.
    let icp_stage = pnlk::fit::Checked {
        transform: refined.refinement.transform,
        fit: refined.fit,
        kept_start: refined.kept_coarse,
    };
    let icp = icp_dict(
        py,
        &refined.refinement,
        &icp_stage,
        cfg.method,
        refined.refinement_elapsed,
    )?;
    let d = lk.copy()?;
    d.set_item("transform", refined.transform.to_rows())?;
    fit_items(&d, &refined.fit)?;
    // As the CLI: the final transform's status (the loop's reason where it was not the start).
    let status = pnlk::fit::status(refined.kept_start, refined.coarse.lk.status.name());
    d.set_item("status", status)?;
    let total = refined.coarse.elapsed + refined.refinement_elapsed;
    d.set_item("elapsed_ms", total.as_secs_f64() * 1e3)?;
    let stages = PyDict::new(py);
    stages.set_item("lk", lk)?;
    stages.set_item("icp", icp)?;
    d.set_item("stages", stages)?;
    Ok(d)
}

/// Scan-to-model registration as `pnlk register --scan` runs it.
fn register_scan<'py>(
    py: Python<'py>,
    net: &pnlk::model::FusedPointNet,
    scan: &PointCloud,
    model: &PointCloud,
    a: &RegisterArgs,
) -> PyResult<Bound<'py, PyDict>> {
    let lk = a.lk_config()?;
    let points = pnlk::scan::points_per_pass(a.points);
    let opts = a.scan_options(points)?;
    let coarse = py
        .detach(|| pnlk::scan::register_scan(net, scan, model, (&lk, 1), &opts))
        .map_err(errors::geom)?;
    if a.refine.is_none() {
        return scan_dict(py, &coarse);
    }
    let cfg = pnlk::scan::refine_config(a.refine_method()?, a.refine_max_distance);
    let refined = py
        .detach(|| pnlk::scan::refine_scan(scan, model, &coarse, &cfg, &opts))
        .map_err(errors::geom)?;
    let d = scan_dict(py, &refined)?;
    let stages = PyDict::new(py);
    stages.set_item("lk", scan_dict(py, &coarse)?)?;
    stages.set_item("icp", scan_dict(py, &refined)?)?;
    d.set_item("stages", stages)?;
    Ok(d)
}

/// `register(source, template, model, args)`: see `pnlk.register`. PointNetLK, then ICP from
/// its result with `refine="icp"` (the dict then holds the final transform and each stage
/// under "stages"), as `pnlk register` runs them.
#[pyfunction]
#[pyo3(signature = (source, template, model, args))]
fn register<'py>(
    py: Python<'py>,
    source: CloudArg,
    template: CloudArg,
    model: &Model,
    args: RegisterArgs,
) -> PyResult<Bound<'py, PyDict>> {
    let source = source.cloud("source", args.skip_invalid)?;
    if args.scan {
        let model_cloud = template.model_cloud(args.skip_invalid, args.seed)?;
        return register_scan(py, model.net_for_scans(), &source, &model_cloud, &args);
    }
    let template = template.cloud("template", args.skip_invalid)?;
    let opts = args.register_options()?;
    let coarse = py
        .detach(|| pnlk::register::register(model.net(), &source, &template, &opts))
        .map_err(errors::geom)?;
    let refine_cfg = args.refine_config()?;
    finish(
        py,
        coarse,
        &source,
        &template,
        &args,
        (&opts, refine_cfg.as_ref()),
    )
}

/// `register_many(pairs, model, args)`: see `pnlk.register_many`. The pairs' features are
/// computed together; each result equals `register`'s for that pair alone.
#[pyfunction(name = "register_many")]
#[pyo3(signature = (pairs, model, args))]
fn register_many_py<'py>(
    py: Python<'py>,
    pairs: Vec<(CloudArg, CloudArg)>,
    model: &Model,
    args: RegisterArgs,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    if args.scan {
        return Err(pyo3::exceptions::PyValueError::new_err(
            "register_many does not take scan=True: register each scan with register()",
        ));
    }
    let clouds = pairs
        .into_iter()
        .enumerate()
        .map(|(i, (s, t))| {
            Ok((
                s.cloud(&format!("pair {i}: source"), args.skip_invalid)?,
                t.cloud(&format!("pair {i}: template"), args.skip_invalid)?,
            ))
        })
        .collect::<PyResult<Vec<_>>>()?;
    let opts = args.register_options()?;
    let refine_cfg = args.refine_config()?;
    let net = model.net();
    let refs: Vec<(&PointCloud, &PointCloud)> = clouds.iter().map(|(s, t)| (s, t)).collect();
    let coarse = py
        .detach(|| register_many(net, &refs, &opts))
        .map_err(errors::geom)?;
    coarse
        .into_iter()
        .zip(&clouds)
        .map(|(r, (s, t))| finish(py, r, s, t, &args, (&opts, refine_cfg.as_ref())))
        .collect()
}

/// `icp(source, template, args)`: see `pnlk.icp`.
#[pyfunction]
#[pyo3(signature = (source, template, args))]
fn icp<'py>(
    py: Python<'py>,
    source: CloudArg,
    template: CloudArg,
    args: IcpArgs,
) -> PyResult<Bound<'py, PyDict>> {
    let (cfg, init) = args.config()?;
    if let Some(opts) = args.scan_options(args.init.is_some().then_some(init))? {
        // As `pnlk icp --scan`.
        let cfg = IcpConfig {
            max_iterations: cfg
                .max_iterations
                .min(pnlk::scan::MAX_ICP_ITERATIONS_PER_PASS),
            ..cfg
        };
        let scan = source.cloud("scan", args.skip_invalid)?;
        let model = template.model_cloud(args.skip_invalid, 0)?;
        let r = py
            .detach(|| pnlk::scan::icp_scan(&scan, &model, &cfg, &opts))
            .map_err(errors::geom)?;
        return scan_dict(py, &r);
    }
    let source = source.cloud("source", args.skip_invalid)?;
    let template = template.cloud("template", args.skip_invalid)?;
    let start = std::time::Instant::now();
    let (r, checked) = py
        .detach(|| {
            let r = pnlk::icp::icp(&source, &template, &init, &cfg)?;
            let scorer = pnlk::fit::FitScorer::new(&source, &template, 0)?;
            Ok((r, scorer.check(&r.transform, Some(&init))))
        })
        .map_err(errors::geom)?;
    icp_dict(py, &r, &checked, cfg.method, start.elapsed())
}

/// `read(path, skip_invalid)`: see `pnlk.read`.
#[pyfunction]
#[pyo3(signature = (path, skip_invalid=false))]
fn read<'py>(
    py: Python<'py>,
    path: std::path::PathBuf,
    skip_invalid: bool,
) -> PyResult<Bound<'py, PyDict>> {
    cloud::read(py, &path, skip_invalid)
}

/// The defaults of the settings, from the core's own (`pnlk/__init__.py` uses them as its
/// keyword arguments' defaults, so the two cannot drift apart).
#[pyfunction]
fn defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    options::defaults(py)
}

#[pymodule]
fn _pnlk(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Model>()?;
    m.add_function(wrap_pyfunction!(register, m)?)?;
    m.add_function(wrap_pyfunction!(register_many_py, m)?)?;
    m.add_function(wrap_pyfunction!(icp, m)?)?;
    m.add_function(wrap_pyfunction!(read, m)?)?;
    m.add_function(wrap_pyfunction!(defaults, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
