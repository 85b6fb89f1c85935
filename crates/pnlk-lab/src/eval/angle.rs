//! Success and errors against the initial rotation angle (and against the source's noise):
//! for each data group, angle, noise level, protocol and trial, a template and a source with a
//! known transform, registered by every method.

use super::methods::{Budget, Kind, Method};
use super::output::{EvalReport, Grid, distinct, group_tables};
use super::symmetry::symmetric_shapes;
use super::{CellSummary, Protocol, RunInfo, Trial, relative_add_s};
use crate::LabError;
use pnlk::icp::IcpMethod;
use pnlk::model::FeatureExtractor;
use pnlk_data::Dataset;
use pnlk_data::modelnet::{HALF1, HALF2, ModelNetSet, PointSource, Split};
use pnlk_data::pairs::{PairSpec, make_pair};
use pnlk_data::procedural::ProceduralSet;
use pnlk_geom::{GeomError, PointCloud, rng};
use rand::Rng;
use std::path::{Path, PathBuf};

/// Dense clouds (in the unit box) that templates and sources are drawn from.
#[derive(Debug, Clone)]
pub struct Group {
    /// Its name ("seen", "unseen", a file…).
    pub name: String,
    /// The shapes, dense (10 000 points), in the unit box.
    pub clouds: Vec<PointCloud>,
}

/// Where an experiment's shapes come from, as `--data` spells it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DataSpec {
    /// `procedural`: pnlk's shapes, the families seen and unseen in training.
    Procedural,
    /// `modelnet40=DIR`: the paper's two halves of the categories.
    ModelNet40(PathBuf),
    /// Any other value: a mesh or cloud file, a group of its own.
    File(PathBuf),
}

impl std::str::FromStr for DataSpec {
    type Err = std::convert::Infallible;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(match s {
            "procedural" => DataSpec::Procedural,
            _ => match s.strip_prefix("modelnet40=") {
                Some(dir) => DataSpec::ModelNet40(dir.into()),
                None => DataSpec::File(s.into()),
            },
        })
    }
}

/// The groups `specs` name: `shapes` per procedural family or ModelNet category, a file's
/// surface densely sampled (10 000 points); all in the unit box.
pub fn groups(specs: &[DataSpec], shapes: usize, seed: u64) -> Result<Vec<Group>, LabError> {
    if shapes == 0 {
        return Err(LabError::Settings("--shapes must be at least 1".into()));
    }
    let mut out = Vec::new();
    for spec in specs {
        match spec {
            DataSpec::Procedural => out.extend(procedural_groups(shapes, seed)?),
            DataSpec::ModelNet40(dir) => out.extend(modelnet_groups(dir, shapes, seed)?),
            DataSpec::File(p) => {
                let loaded = pnlk_io::load(p)?;
                let mut dense = match loaded.mesh() {
                    Some(m) => m.sample_surface(10_000, &mut rng(seed))?.without_normals(),
                    None => loaded.cloud.without_normals(),
                };
                dense.normalize_unit_box()?;
                out.push(Group {
                    name: p.file_name().map_or_else(
                        || p.display().to_string(),
                        |f| f.to_string_lossy().into_owned(),
                    ),
                    clouds: vec![dense],
                });
            }
        }
    }
    if out.is_empty() {
        return Err(LabError::Settings(
            "no data: pass --data procedural, modelnet40=DIR or files".into(),
        ));
    }
    Ok(out)
}

/// Settings of the angle (and noise) experiment.
#[derive(Debug, Clone)]
pub struct AngleConfig {
    /// Initial angles, degrees. With `uniform_angles`, each is a maximum instead: the angle
    /// of every trial is uniform in `[0, a]`.
    pub angles: Vec<f64>,
    /// Draw each trial's angle uniformly below the setting.
    pub uniform_angles: bool,
    /// Source noise standard deviations.
    pub noise: Vec<f64>,
    /// The protocols to run.
    pub protocols: Vec<Protocol>,
    /// Trials per group, angle, noise level and protocol (cycling through the group's shapes).
    pub trials: usize,
    /// `trials` counts per shape of each group instead (the demo's).
    pub trials_per_shape: bool,
    /// Points per cloud.
    pub points: usize,
    /// Each translation component is uniform in `[0, this]`.
    pub max_translation: f64,
    /// The iteration budget.
    pub budget: Budget,
    /// The seed of every random choice.
    pub seed: u64,
}

impl Default for AngleConfig {
    fn default() -> Self {
        Self {
            angles: (0..=9).map(|i| 10.0 * i as f64).collect(),
            uniform_angles: false,
            noise: vec![0.0],
            protocols: vec![Protocol::Resample, Protocol::Exact],
            trials: 20,
            trials_per_shape: false,
            points: 1000,
            max_translation: 0.3,
            budget: Budget::default(),
            seed: 1,
        }
    }
}

/// The procedural families, seen and unseen in training, `per_family` fresh shapes of each
/// (the seed differs from training's).
pub fn procedural_groups(per_family: usize, seed: u64) -> Result<Vec<Group>, pnlk_data::DataError> {
    let mk = |name: &str, set: ProceduralSet| -> Result<Group, pnlk_data::DataError> {
        Ok(Group {
            name: name.into(),
            clouds: (0..set.len())
                .map(|i| set.get(i).map(|s| s.cloud))
                .collect::<Result<_, _>>()?,
        })
    };
    Ok(vec![
        mk(
            "seen",
            ProceduralSet::seen(per_family, 10_000, seed ^ 0xE7A1),
        )?,
        mk(
            "unseen",
            ProceduralSet::unseen(per_family, 10_000, seed ^ 0xE7A1),
        )?,
    ])
}

/// ModelNet40 under `root`: the paper's first half of the categories as "seen", the second
/// as "unseen" (test split, or the `.off` files directly in each category folder), at most
/// `per_category` meshes each, surface-sampled.
pub fn modelnet_groups(
    root: &Path,
    per_category: usize,
    seed: u64,
) -> Result<Vec<Group>, pnlk_data::DataError> {
    let mut out = Vec::new();
    for (name, cats) in [("seen", &HALF1), ("unseen", &HALF2)] {
        let set = ModelNetSet::open(root, Split::Test, cats, 10_000, PointSource::Surface, seed)
            .or_else(|_| {
                ModelNetSet::open(root, Split::Flat, cats, 10_000, PointSource::Surface, seed)
            });
        let Ok(mut set) = set else { continue };
        if set.is_hdf5() {
            // 2048 points a shape: all of them, not resampled with repeats to 10 000.
            set.points = 0;
        }
        let mut count = vec![0usize; cats.len()];
        let mut clouds = Vec::new();
        for (i, label) in set.labels().into_iter().enumerate() {
            if count[label] >= per_category {
                continue;
            }
            count[label] += 1;
            clouds.push(set.get(i)?.cloud);
        }
        out.push(Group {
            name: format!("modelnet40 {name}"),
            clouds,
        });
    }
    if out.is_empty() {
        return Err(pnlk_data::DataError::Layout(format!(
            "{}: no ModelNet40 shapes (expected <root>/<category>/test/*.off, <root>/<category>/*.off, or the HDF5 release: shape_names.txt and ply_data_test*.h5)",
            root.display()
        )));
    }
    Ok(out)
}

impl AngleConfig {
    /// The pairs [`run`] registers over `groups`.
    pub fn pair_count(&self, groups: &[Group]) -> usize {
        let trials: usize = groups.iter().map(|g| self.trials_of(g)).sum();
        trials * self.angles.len() * self.noise.len() * self.protocols.len()
    }

    /// The trials per angle, noise level and protocol of group `g`.
    fn trials_of(&self, g: &Group) -> usize {
        match (g.clouds.len(), self.trials_per_shape) {
            (0, _) => 0,
            (n, true) => n * self.trials,
            (_, false) => self.trials,
        }
    }
}

/// The fewest points per cloud [`run`] accepts.
pub const MIN_POINTS: usize = 8;

/// Runs every trial; `tick(done, total)` is called after each pair (all methods).
pub fn run(
    groups: &[Group],
    methods: &[Method],
    cfg: &AngleConfig,
    mut tick: impl FnMut(usize, usize),
) -> Result<Vec<Trial>, GeomError> {
    if cfg.trials == 0 || cfg.points < MIN_POINTS {
        return Err(GeomError::InvalidParameter(format!(
            "an angle grid needs at least 1 trial and {MIN_POINTS} points per cloud (got {} and {})",
            cfg.trials, cfg.points
        )));
    }
    let total = cfg.pair_count(groups);
    let mut done = 0;
    let mut trials = Vec::new();
    for (gi, g) in groups.iter().enumerate() {
        if g.clouds.is_empty() {
            continue;
        }
        let symmetric = symmetric_shapes(&g.clouds, cfg.seed)?;
        for (ai, &angle) in cfg.angles.iter().enumerate() {
            for (ni, &noise) in cfg.noise.iter().enumerate() {
                for t in 0..cfg.trials_of(g) {
                    // The same pairs for both protocols, apart from how the source is made.
                    let seed = cfg.seed
                        ^ ((gi as u64) << 48)
                        ^ ((ai as u64) << 36)
                        ^ ((ni as u64) << 24)
                        ^ t as u64;
                    let dense = &g.clouds[t % g.clouds.len()];
                    let template = dense.resample(cfg.points, &mut rng(seed.wrapping_add(17)))?;
                    let a = if cfg.uniform_angles {
                        rng(seed.wrapping_add(29)).random::<f64>() * angle
                    } else {
                        angle
                    };
                    for &protocol in &cfg.protocols {
                        let spec = PairSpec {
                            angle_deg: a.clamp(0.0, 180.0),
                            max_translation: cfg.max_translation,
                            resample: (protocol == Protocol::Resample).then_some(cfg.points),
                            noise,
                            seed,
                        };
                        let from = if protocol == Protocol::Exact {
                            &template
                        } else {
                            dense
                        };
                        let pair = make_pair(from, &spec)?;
                        // The dense surface in the source's frame: ADD-S's reference.
                        let reference = dense.transformed(&pair.truth.inverse());
                        let estimates =
                            Method::run_all(methods, &pair.source, &template, &cfg.budget)?;
                        for (m, estimate) in methods.iter().zip(estimates) {
                            let add_s = relative_add_s(
                                (&pair.source, Some(&reference)),
                                &template,
                                &estimate.transform,
                                &pair.truth,
                            )?;
                            trials.push(Trial {
                                group: g.name.clone(),
                                method: m.name.clone(),
                                protocol,
                                angle_deg: angle,
                                noise,
                                index: t,
                                estimate: estimate.transform,
                                truth: pair.truth,
                                seconds: estimate.seconds,
                                confidence: Some(estimate.confidence),
                                add_s: Some(add_s),
                                symmetric: Some(symmetric[t % g.clouds.len()]),
                            });
                        }
                        done += 1;
                        tick(done, total);
                    }
                }
            }
        }
    }
    Ok(trials)
}

/// What an angle-grid report is against: the initial angle (`eval angle`) or the source's
/// noise (`eval noise`, the angles uniform up to `cfg.angles[0]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    /// Success against the initial angle, per group and protocol.
    Angle,
    /// Success against the noise, per group.
    Noise,
}

impl Axis {
    fn x(self, c: &CellSummary) -> f64 {
        match self {
            Axis::Angle => c.angle_deg,
            Axis::Noise => c.noise,
        }
    }
}

/// The angle or noise experiment's report: success and median error per group (and
/// protocol), value on the `axis` and method. `tick(done, total)` after each pair.
pub fn report(
    groups: &[Group],
    methods: &[Method],
    (cfg, axis): (&AngleConfig, Axis),
    info: &RunInfo,
    tick: impl FnMut(usize, usize),
) -> Result<EvalReport, LabError> {
    let trials = run(groups, methods, cfg, tick)?;
    let (name, x_label) = match axis {
        Axis::Angle => ("angle", "initial rotation angle (degrees)"),
        Axis::Noise => ("noise", "noise standard deviation (unit box)"),
    };
    let grid = Grid::new(trials, info, x_label, |c| axis.x(c));
    let cells = &grid.cells;
    let mut tables = String::new();
    for (g, pr) in distinct(cells.iter().map(|x| (x.group.clone(), x.protocol))) {
        let sub: Vec<CellSummary> = cells
            .iter()
            .filter(|x| x.group == g && x.protocol == pr)
            .cloned()
            .collect();
        let (title, row): (String, fn(&CellSummary) -> String) = match axis {
            Axis::Angle => (format!("{g}, {pr} protocol"), |x| {
                format!("{:.0}°", x.angle_deg)
            }),
            Axis::Noise => (g.clone(), |x| format!("{}", x.noise)),
        };
        tables.push_str(&group_tables(&sub, &title, name, row));
    }
    let text = match axis {
        Axis::Angle => format!(
            "Each trial: a template of {} points drawn from a shape in the unit box and a source rotated by the angle about a \
uniform random axis and translated by U[0, 0.3]³; protocols: `resample` (the source is an independent sample of \
the surface) and `exact` (the source is the template's own points, as in the references). {} trials per cell; PointNetLK {} \
updates ({}), ICP at most {} iterations from the centroid alignment. Model: {}.",
            cfg.points,
            cfg.trials,
            cfg.budget.lk_iterations,
            info.lk.describe(),
            cfg.budget.icp_iterations,
            info.model
        ),
        Axis::Noise => format!(
            "Each trial: a template of {} points, a source resampled independently, rotated by an angle uniform in [0°, {}°] \
about a random axis, translated by U[0, 0.3]³, with Gaussian noise of the given standard deviation on every source point.",
            cfg.points,
            cfg.angles.first().copied().unwrap_or(0.0)
        ),
    };
    grid.report(name, &text, tables, (info.thresholds, cfg.seed))
}

/// The noise experiment's methods: PointNetLK with each named model, then point-to-point ICP.
pub fn noise_methods<'a>(
    nets: &'a [(String, pnlk::model::FusedPointNet)],
    lk: pnlk::lk::LkConfig,
) -> Vec<Method<'a>> {
    let mut methods: Vec<Method> = nets
        .iter()
        .map(|(name, net)| Method {
            name: format!("PointNetLK {name}"),
            kind: Kind::Lk(net as &dyn FeatureExtractor, lk),
        })
        .collect();
    methods.push(Method {
        name: "ICP point-to-point".into(),
        kind: Kind::Icp(IcpMethod::PointToPoint),
    });
    methods
}
