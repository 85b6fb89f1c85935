//! ICP, the classical baseline and the refinement stage: point-to-point (Besl–McKay, closed-form
//! step by SVD with the reflection fix), point-to-plane (linearised 6×6 step) and generalized
//! ICP (plane-to-plane, Segal–Haehnel–Thrun: a Gauss–Newton step on both clouds' local plane
//! covariances, the robust choice for partial scans), with a
//! maximum correspondence distance, trimming of the worst pairs, an initial transform, and
//! correspondences by kd-tree or by brute force (the paper's O(n²) timing baseline), in
//! parallel over the source points.
//!
//! The correspondences ([`correspond`]) and the error model of each step ([`step`]) are apart
//! from the loop here.

pub mod correspond;
pub mod step;

use correspond::Matcher;
use nalgebra::Matrix3;
use pnlk_geom::normals::{estimate_normals_with, plane_covariances_with};
use pnlk_geom::{GeomError, NearestNeighbors, PointCloud, Se3, Spread};
use rayon::prelude::*;
use strum::{Display, EnumString, VariantNames};

pub use step::best_fit;

/// The error ICP minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Display, EnumString, VariantNames)]
#[strum(serialize_all = "kebab-case")]
pub enum IcpMethod {
    /// Σ |R·p + t − q|² (Besl–McKay).
    #[default]
    #[strum(to_string = "point-to-point", serialize = "p2p")]
    PointToPoint,
    /// Σ ((R·p + t − q)·n_q)² (Chen–Medioni), normals of the template.
    #[strum(to_string = "point-to-plane", serialize = "p2l")]
    PointToPlane,
    /// Σ rᵀ (C_q + R C_p Rᵀ)⁻¹ r, r = q − (R·p + t) (generalized ICP): both clouds' plane
    /// covariances from their neighbours.
    #[strum(
        to_string = "gicp",
        serialize = "generalized",
        serialize = "plane-to-plane"
    )]
    Gicp,
}

/// ICP settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpConfig {
    /// Point-to-point or point-to-plane.
    pub method: IcpMethod,
    /// The most iterations to run.
    pub max_iterations: usize,
    /// Stop when an update rotates by less than this (radians) and moves by less than this; a
    /// negative value never stops early.
    pub tolerance: f64,
    /// Ignore pairs farther apart than this (`None`: use every pair).
    pub max_distance: Option<f64>,
    /// Drop this fraction of the pairs with the largest distances in every iteration (0–0.9).
    pub trim: f64,
    /// Nearest neighbours by scanning every template point instead of a kd-tree.
    pub brute_force: bool,
    /// Neighbours for the template's PCA normals when it has none (point-to-plane), and for
    /// both clouds' covariances (generalized ICP).
    pub normal_neighbours: usize,
}

impl Default for IcpConfig {
    fn default() -> Self {
        Self {
            method: IcpMethod::PointToPoint,
            max_iterations: 50,
            tolerance: 1e-6,
            max_distance: None,
            trim: 0.0,
            brute_force: false,
            normal_neighbours: 20,
        }
    }
}

/// The outcome of a registration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpResult {
    /// Maps the source onto the template.
    pub transform: Se3,
    /// Iterations run.
    pub iterations: usize,
    /// Whether the update fell below the tolerance.
    pub converged: bool,
    /// Root mean square distance of the inlier pairs at the end.
    pub rmse: f64,
    /// The fraction of source points with a pair within the maximum distance at the end (all
    /// points when there is none), like Open3D's fitness.
    pub fitness: f64,
}

/// One 3×3 covariance per point.
type Covariances = Vec<Matrix3<f64>>;

impl IcpResult {
    /// `"kept-start"` where the start was kept (`kept_start`), else whether ICP converged.
    pub fn status(&self, kept_start: bool) -> &'static str {
        let stopped = if self.converged {
            "converged"
        } else {
            "max-iterations"
        };
        crate::fit::status(kept_start, stopped)
    }
}

/// Registers `source` onto `template` from `init`.
pub fn icp(
    source: &PointCloud,
    template: &PointCloud,
    init: &Se3,
    cfg: &IcpConfig,
) -> Result<IcpResult, GeomError> {
    icp_stages(source, template, init, cfg, &[cfg.max_distance])
}

/// ICP in stages, each from the last one's result with its own maximum correspondence
/// distance (`max_distances`, in order; `cfg.max_distance` is not used) and up to
/// `cfg.max_iterations` iterations: a coarse-to-fine schedule. The result's `iterations`
/// counts every stage's; the rest is the last stage's.
pub fn icp_stages(
    source: &PointCloud,
    template: &PointCloud,
    init: &Se3,
    cfg: &IcpConfig,
    max_distances: &[Option<f64>],
) -> Result<IcpResult, GeomError> {
    IcpProblem::new(source, template, cfg)?.run(init, max_distances)
}

/// One pair prepared for ICP (the trees, normals and covariances computed once), to run
/// from several starts or in several schedules.
pub struct IcpProblem<'a> {
    source: &'a PointCloud,
    template: &'a PointCloud,
    cfg: IcpConfig,
    tree: Option<NearestNeighbors>,
    normals: Option<Vec<[f32; 3]>>,
    /// Generalized ICP: the covariances of both clouds in their own frames.
    covariances: Option<(Covariances, Covariances)>,
}

impl<'a> IcpProblem<'a> {
    /// Checks the clouds and the settings and prepares what `cfg.method` needs.
    pub fn new(
        source: &'a PointCloud,
        template: &'a PointCloud,
        cfg: &IcpConfig,
    ) -> Result<Self, GeomError> {
        source.validate()?;
        template.validate()?;
        Spread::require(source.points(), "source", Spread::Planar)?;
        Spread::require(template.points(), "template", Spread::Planar)?;
        if !(0.0..=0.9).contains(&cfg.trim) {
            return Err(GeomError::InvalidParameter(format!(
                "trim fraction {} must be within [0, 0.9]",
                cfg.trim
            )));
        }
        let tree = if cfg.brute_force && cfg.method == IcpMethod::PointToPoint {
            None
        } else {
            Some(NearestNeighbors::new(template.points())?)
        };
        let normals: Option<Vec<[f32; 3]>> = match cfg.method {
            IcpMethod::PointToPoint | IcpMethod::Gicp => None,
            IcpMethod::PointToPlane => Some(match template.normals() {
                Some(n) => n.to_vec(),
                None => estimate_normals_with(
                    tree.as_ref().expect("built for point-to-plane"),
                    template.points(),
                    cfg.normal_neighbours,
                ),
            }),
        };
        let covariances = match cfg.method {
            IcpMethod::Gicp => {
                let k = cfg.normal_neighbours;
                let source_tree = NearestNeighbors::new(source.points())?;
                Some((
                    plane_covariances_with(&source_tree, source.points(), k),
                    plane_covariances_with(
                        tree.as_ref().expect("built for generalized ICP"),
                        template.points(),
                        k,
                    ),
                ))
            }
            _ => None,
        };
        Ok(Self {
            source,
            template,
            cfg: *cfg,
            tree,
            normals,
            covariances,
        })
    }

    /// The cloud moved.
    pub fn source(&self) -> &'a PointCloud {
        self.source
    }

    /// The cloud it is moved onto.
    pub fn template(&self) -> &'a PointCloud {
        self.template
    }

    /// The settings it runs with.
    pub fn config(&self) -> &IcpConfig {
        &self.cfg
    }

    /// ICP from `init` in stages (see [`icp_stages`]).
    pub fn run(&self, init: &Se3, max_distances: &[Option<f64>]) -> Result<IcpResult, GeomError> {
        self.run_for(init, max_distances, self.cfg.max_iterations)
    }

    /// [`IcpProblem::run`] with at most `max_iterations` per stage instead of the settings'.
    pub fn run_for(
        &self,
        init: &Se3,
        max_distances: &[Option<f64>],
        max_iterations: usize,
    ) -> Result<IcpResult, GeomError> {
        let (source, template, cfg) = (self.source, self.template, &self.cfg);
        if max_distances.is_empty() {
            return Err(GeomError::InvalidParameter(
                "ICP needs at least one stage".into(),
            ));
        }
        for d in max_distances.iter().flatten() {
            if d.is_nan() || *d <= 0.0 {
                return Err(GeomError::InvalidParameter(format!(
                    "maximum correspondence distance {d} must be positive"
                )));
            }
        }
        let mut moved_cov: Vec<Matrix3<f64>> = Vec::new();
        let matcher = Matcher::new(
            template.points(),
            if cfg.brute_force {
                None
            } else {
                self.tree.as_ref()
            },
        );
        let mut g = *init;
        let mut converged = false;
        let mut iterations = 0;
        let mut max_d2 = f64::INFINITY;
        let mut moved: Vec<[f32; 3]> = Vec::with_capacity(source.len());
        for stage in max_distances {
            max_d2 = stage.map_or(f64::INFINITY, |d| d * d);
            converged = false;
            for _ in 0..max_iterations {
                moved.clear();
                moved.extend(source.points().iter().map(|p| g.apply_f32(*p)));
                let mut pairs = matcher.pairs(&moved, max_d2);
                trim(&mut pairs, cfg.trim);
                let step = match cfg.method {
                    IcpMethod::PointToPoint => {
                        step::point_to_point(&moved, template.points(), &pairs)
                    }
                    IcpMethod::PointToPlane => step::point_to_plane(
                        &moved,
                        template.points(),
                        self.normals.as_deref().unwrap_or(&[]),
                        &pairs,
                    ),
                    IcpMethod::Gicp => {
                        let (source_cov, template_cov) =
                            self.covariances.as_ref().expect("computed in new");
                        let r = g.rotation;
                        moved_cov.clear();
                        moved_cov.extend(source_cov.iter().map(|c| r * c * r.transpose()));
                        step::plane_to_plane(
                            &moved,
                            &moved_cov,
                            template.points(),
                            template_cov,
                            &pairs,
                        )
                    }
                };
                let Some(step) = step else { break };
                iterations += 1;
                g = step.compose(&g);
                if pnlk_geom::so3::angle(&step.rotation) < cfg.tolerance
                    && step.translation.norm() < cfg.tolerance
                {
                    converged = true;
                    break;
                }
            }
        }
        moved.clear();
        moved.extend(source.points().iter().map(|p| g.apply_f32(*p)));
        let pairs = matcher.pairs(&moved, max_d2);
        let rmse = if pairs.is_empty() {
            f64::INFINITY
        } else {
            (pairs.par_iter().map(|p| p.2).sum::<f64>() / pairs.len() as f64).sqrt()
        };
        Ok(IcpResult {
            transform: g,
            iterations,
            converged,
            rmse,
            fitness: pairs.len() as f64 / source.len() as f64,
        })
    }
}

/// Keeps the `1 − fraction` pairs with the smallest distances.
fn trim(pairs: &mut Vec<(usize, usize, f64)>, fraction: f64) {
    if fraction <= 0.0 || pairs.len() < 4 {
        return;
    }
    let keep = ((1.0 - fraction) * pairs.len() as f64).round().max(3.0) as usize;
    if keep < pairs.len() {
        pairs.select_nth_unstable_by(keep - 1, |a, b| a.2.total_cmp(&b.2));
        pairs.truncate(keep);
    }
}
