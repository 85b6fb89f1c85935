//! Success and errors against the initial rotation angle (and against the source's noise):
//! for each data group, angle, noise level, protocol and trial, a template and a source with a
//! known transform, registered by every method.

use super::methods::{Budget, Method};
use super::{Protocol, Trial};
use pnlk_data::Dataset;
use pnlk_data::modelnet::{HALF1, HALF2, ModelNetSet, PointSource, Split};
use pnlk_data::pairs::{PairSpec, make_pair};
use pnlk_data::procedural::ProceduralSet;
use pnlk_geom::{GeomError, PointCloud, rng};
use rand::Rng;
use std::path::Path;

/// Dense clouds (in the unit box) that templates and sources are drawn from.
#[derive(Debug, Clone)]
pub struct Group {
    /// Its name ("seen", "unseen", a file…).
    pub name: String,
    /// The shapes, dense (10 000 points), in the unit box.
    pub clouds: Vec<PointCloud>,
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

/// Runs every trial; `tick` is called after each pair (all methods).
pub fn run(
    groups: &[Group],
    methods: &[Method],
    cfg: &AngleConfig,
    mut tick: impl FnMut(),
) -> Result<Vec<Trial>, GeomError> {
    let mut trials = Vec::new();
    for (gi, g) in groups.iter().enumerate() {
        if g.clouds.is_empty() {
            continue;
        }
        for (ai, &angle) in cfg.angles.iter().enumerate() {
            for (ni, &noise) in cfg.noise.iter().enumerate() {
                for t in 0..cfg.trials {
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
                        let estimates =
                            Method::run_all(methods, &pair.source, &template, &cfg.budget)?;
                        for (m, estimate) in methods.iter().zip(estimates) {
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
                            });
                        }
                        tick();
                    }
                }
            }
        }
    }
    Ok(trials)
}
