//! The registration methods compared: PointNetLK with a model, ICP of either kind, and
//! PointNetLK refined by ICP, each with the iteration budget of the protocol.

use pnlk::half_turn::turned_back_if_better;
use pnlk::icp::{IcpConfig, IcpMethod, IcpProblem, icp};
use pnlk::lk::LkConfig;
use pnlk::model::FeatureExtractor;
use pnlk::overlap::{OverlapMode, align_overlap};
use pnlk::register::{RegisterOptions, register};
use pnlk::search::{SearchConfig, SearchMode};
use pnlk_geom::{GeomError, PointCloud, Se3};
use std::time::Instant;

/// What a method does.
#[derive(Clone, Copy)]
pub enum Kind<'a> {
    /// PointNetLK with this model and loop (its `max_iterations` comes from the [`Budget`]).
    Lk(&'a dyn FeatureExtractor, LkConfig),
    /// ICP from the centroid alignment (or the identity, see [`Budget`]).
    Icp(IcpMethod),
    /// PointNetLK, then ICP from its estimate.
    LkIcp(&'a dyn FeatureExtractor, LkConfig, IcpMethod),
    /// PointNetLK with the partial-overlap stage where `pnlk register` runs it
    /// ([`pnlk::overlap`], `--overlap auto`).
    LkOverlap(&'a dyn FeatureExtractor, LkConfig),
    /// The partial-overlap stage alone from ICP's start: generalized ICP, coarse to fine.
    Gicp,
    /// PointNetLK with the orientation search where `pnlk register` runs it
    /// ([`pnlk::search`], `--search auto`), then ICP from its estimate where a method is given.
    LkSearch(&'a dyn FeatureExtractor, LkConfig, Option<IcpMethod>),
    /// Go-ICP with its default settings: global, no start.
    GoIcp,
}

/// A named method.
#[derive(Clone)]
pub struct Method<'a> {
    /// Its name in tables, files and plots.
    pub name: String,
    /// What it runs.
    pub kind: Kind<'a>,
}

/// The iteration budgets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budget {
    /// PointNetLK updates.
    pub lk_iterations: usize,
    /// ICP iterations at most.
    pub icp_iterations: usize,
    /// ICP alone starts from the centroid alignment (as PointNetLK centres both clouds);
    /// otherwise from the identity (for partial scans, whose centroids differ).
    pub icp_from_centroids: bool,
    /// ICP's trimming: the fraction of the worst correspondences left out of each step
    /// (partial overlap needs it).
    pub icp_trim: f64,
}

impl Default for Budget {
    /// The paper's protocol: 10 iterations of each.
    fn default() -> Self {
        Self {
            lk_iterations: 10,
            icp_iterations: 10,
            icp_from_centroids: true,
            icp_trim: 0.0,
        }
    }
}

/// The translation that moves the source's centroid onto the template's.
pub fn centroid_alignment(source: &PointCloud, template: &PointCloud) -> Result<Se3, GeomError> {
    let (s, t) = (source.centroid()?, template.centroid()?);
    Ok(Se3::from_translation(nalgebra::Vector3::new(
        t[0] - s[0],
        t[1] - s[1],
        t[2] - s[2],
    )))
}

/// One method's estimate of a pair and the wall time it took.
#[derive(Debug, Clone, Copy)]
pub struct Estimate {
    /// Source → template.
    pub transform: Se3,
    /// Seconds, the PointNetLK stage included for PointNetLK + ICP.
    pub seconds: f64,
    /// The estimate's geometric confidence ([`pnlk::fit`]; not counted in `seconds`).
    pub confidence: f64,
}

impl Method<'_> {
    /// Registers `source` onto `template` with every method. A PointNetLK stage that two
    /// methods share (PointNetLK alone and PointNetLK + ICP with the same model and loop) runs
    /// once: the loop is deterministic, so the estimates are those of separate runs, and its
    /// time is counted in both.
    pub fn run_all(
        methods: &[Method],
        source: &PointCloud,
        template: &PointCloud,
        budget: &Budget,
    ) -> Result<Vec<Estimate>, GeomError> {
        let scorer = pnlk::fit::FitScorer::new(source, template, 0)?;
        type Key = (*const (), LkConfig, OverlapMode, SearchMode);
        let mut coarse: Vec<(Key, Estimate)> = Vec::new();
        let mut lk_stage =
            |net: &dyn FeatureExtractor, lk: LkConfig, overlap: OverlapMode, search: SearchMode| {
                let key = (
                    (net as *const dyn FeatureExtractor).cast::<()>(),
                    lk,
                    overlap,
                    search,
                );
                if let Some(&(_, e)) = coarse.iter().find(|c| c.0 == key) {
                    return Ok::<_, GeomError>(e);
                }
                let start = Instant::now();
                let options = RegisterOptions {
                    points: 0,
                    lk: LkConfig {
                        max_iterations: budget.lk_iterations,
                        ..lk
                    },
                    overlap,
                    search: SearchConfig {
                        mode: search,
                        ..SearchConfig::default()
                    },
                    ..RegisterOptions::default()
                };
                let r = register(net, source, template, &options)?;
                let e = Estimate {
                    transform: r.transform,
                    seconds: start.elapsed().as_secs_f64(),
                    confidence: r.fit.confidence,
                };
                coarse.push((key, e));
                Ok(e)
            };
        let icp_cfg = |method| IcpConfig {
            method,
            max_iterations: budget.icp_iterations,
            trim: budget.icp_trim,
            ..IcpConfig::default()
        };
        let icp_start = || {
            if budget.icp_from_centroids {
                centroid_alignment(source, template)
            } else {
                Ok(Se3::identity())
            }
        };
        let refined = |c: Estimate, method| -> Result<Estimate, GeomError> {
            let start = Instant::now();
            // As `register --refine icp` does on whole shapes: the result turned over too.
            let cfg = icp_cfg(method);
            let problem = IcpProblem::new(source, template, &cfg)?;
            let r = problem.run(&c.transform, &[cfg.max_distance])?;
            let transform = turned_back_if_better(&problem, r, &scorer)?.transform;
            Ok(Estimate {
                transform,
                seconds: c.seconds + start.elapsed().as_secs_f64(),
                confidence: scorer.fit(&transform).confidence,
            })
        };
        use {OverlapMode as O, SearchMode as S};
        methods
            .iter()
            .map(|m| {
                Ok(match m.kind {
                    Kind::Lk(net, lk) => lk_stage(net, lk, O::Off, S::Off)?,
                    Kind::LkOverlap(net, lk) => lk_stage(net, lk, O::Auto, S::Off)?,
                    Kind::LkSearch(net, lk, then) => {
                        let c = lk_stage(net, lk, O::Off, S::Auto)?;
                        match then {
                            Some(method) => refined(c, method)?,
                            None => c,
                        }
                    }
                    Kind::Gicp => {
                        let start = Instant::now();
                        let a = align_overlap(source, template, &[icp_start()?], &[], &scorer, 0)?;
                        Estimate {
                            transform: a.transform,
                            seconds: start.elapsed().as_secs_f64(),
                            confidence: a.fit.confidence,
                        }
                    }
                    Kind::GoIcp => {
                        let r = pnlk::goicp::goicp(source, template, &Default::default())?;
                        Estimate {
                            transform: r.transform,
                            seconds: r.elapsed.as_secs_f64(),
                            confidence: scorer.fit(&r.transform).confidence,
                        }
                    }
                    Kind::Icp(method) => {
                        let start = Instant::now();
                        let init = icp_start()?;
                        let transform = icp(source, template, &init, &icp_cfg(method))?.transform;
                        Estimate {
                            transform,
                            seconds: start.elapsed().as_secs_f64(),
                            confidence: scorer.fit(&transform).confidence,
                        }
                    }
                    Kind::LkIcp(net, lk, method) => {
                        refined(lk_stage(net, lk, O::Off, S::Off)?, method)?
                    }
                })
            })
            .collect()
    }
}

/// A method as the command line names it.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, strum::Display, strum::EnumString, strum::VariantNames,
)]
pub enum MethodSpec {
    /// PointNetLK with the model.
    #[strum(serialize = "lk")]
    Lk,
    /// Point-to-point ICP.
    #[strum(serialize = "icp")]
    Icp,
    /// Point-to-plane ICP.
    #[strum(serialize = "icp-pl")]
    IcpPl,
    /// PointNetLK, then point-to-point ICP.
    #[strum(serialize = "lk+icp")]
    LkIcp,
    /// PointNetLK, then point-to-plane ICP.
    #[strum(serialize = "lk+icp-pl")]
    LkIcpPl,
    /// PointNetLK with the partial-overlap stage where `pnlk register` runs it.
    #[strum(serialize = "lk+overlap")]
    LkOverlap,
    /// Generalized ICP, coarse to fine (the partial-overlap stage alone).
    #[strum(serialize = "gicp")]
    Gicp,
    /// PointNetLK with the orientation search where `pnlk register` runs it.
    #[strum(serialize = "lk+search")]
    LkSearch,
    /// The same, then point-to-plane ICP.
    #[strum(serialize = "lk+search+icp-pl")]
    LkSearchIcpPl,
    /// Go-ICP (globally optimal; seconds a pair).
    #[strum(serialize = "goicp")]
    GoIcp,
}

/// The methods `specs` name, for a model named `model_name` whose PointNetLK runs the loop
/// `lk` (its `max_iterations` comes from the [`Budget`]).
pub fn methods<'a>(
    specs: &[MethodSpec],
    net: &'a dyn FeatureExtractor,
    model_name: &str,
    lk: LkConfig,
) -> Vec<Method<'a>> {
    let lk_name = format!("PointNetLK ({model_name})");
    specs
        .iter()
        .map(|m| {
            let (name, kind) = match m {
                MethodSpec::Lk => (lk_name.clone(), Kind::Lk(net, lk)),
                MethodSpec::Icp => (
                    "ICP point-to-point".to_string(),
                    Kind::Icp(IcpMethod::PointToPoint),
                ),
                MethodSpec::IcpPl => (
                    "ICP point-to-plane".to_string(),
                    Kind::Icp(IcpMethod::PointToPlane),
                ),
                MethodSpec::LkIcp => (
                    format!("{lk_name} + ICP"),
                    Kind::LkIcp(net, lk, IcpMethod::PointToPoint),
                ),
                MethodSpec::LkIcpPl => (
                    format!("{lk_name} + ICP point-to-plane"),
                    Kind::LkIcp(net, lk, IcpMethod::PointToPlane),
                ),
                MethodSpec::LkOverlap => {
                    (format!("{lk_name}, overlap auto"), Kind::LkOverlap(net, lk))
                }
                MethodSpec::Gicp => ("GICP (coarse to fine)".to_string(), Kind::Gicp),
                MethodSpec::LkSearch => (
                    format!("{lk_name}, search auto"),
                    Kind::LkSearch(net, lk, None),
                ),
                MethodSpec::LkSearchIcpPl => (
                    format!("{lk_name}, search auto + ICP point-to-plane"),
                    Kind::LkSearch(net, lk, Some(IcpMethod::PointToPlane)),
                ),
                MethodSpec::GoIcp => ("Go-ICP".to_string(), Kind::GoIcp),
            };
            Method { name, kind }
        })
        .collect()
}
