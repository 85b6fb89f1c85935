//! The demo: registration pairs from built-in shapes (and the shared real data when present),
//! registered from known initial angles, summarised per angle. It is the angle experiment
//! ([`crate::eval::angle`]) on the demo's data and methods, the resample protocol only.
//!
//! Each pair is registered by every [`Method`] asked for (point-to-point ICP, PointNetLK with
//! a model, PointNetLK refined by ICP).

use crate::eval::angle::{AngleConfig, Group};
use crate::eval::methods::{Budget, Kind, Method};
use crate::eval::output::distinct;
use crate::eval::{CellSummary, Protocol, summarise};
use crate::report::PAPER_THRESHOLDS;
use pnlk::icp::IcpMethod;
use pnlk::lk::LkConfig;
use pnlk::model::FeatureExtractor;
use pnlk_geom::{PointCloud, TriangleMesh, rng, shapes};
use std::path::{Path, PathBuf};

/// Demo settings.
#[derive(Debug, Clone)]
pub struct DemoConfig {
    /// Initial rotation angles, degrees.
    pub angles: Vec<f64>,
    /// Pairs per shape and angle.
    pub trials: usize,
    /// Points in each cloud (2048 by default, as in ModelNet40's HDF5 clouds: at 1000 the
    /// features' sampling noise alone moves PointNetLK's translation by about 0.004).
    pub points: usize,
    /// The seed of every random choice.
    pub seed: u64,
    /// PointNetLK updates (the paper's protocol: 10).
    pub lk_iterations: usize,
    /// ICP iterations at most (ICP starts from the centroid alignment, as LK does).
    pub icp_iterations: usize,
    /// Shapes per unseen procedural family.
    pub shapes_per_family: usize,
}

impl Default for DemoConfig {
    /// The quick demo: 0°, 30°, 60° and 90°, two pairs per shape (about a minute on two cores
    /// with the shared data).
    fn default() -> Self {
        Self {
            angles: vec![0.0, 30.0, 60.0, 90.0],
            trials: 2,
            points: 2048,
            seed: 1,
            lk_iterations: 10,
            icp_iterations: 50,
            shapes_per_family: 1,
        }
    }
}

impl DemoConfig {
    /// The README's large table: 0°–90° in steps of 10°, 5 pairs per shape, 4 shapes per
    /// unseen family.
    pub fn full() -> Self {
        Self {
            angles: (0..=9).map(|i| 10.0 * i as f64).collect(),
            trials: 5,
            shapes_per_family: 4,
            ..Self::default()
        }
    }
}

fn dense(mesh: &TriangleMesh, seed: u64) -> Result<PointCloud, pnlk_geom::GeomError> {
    let mut c = mesh
        .sample_surface(10_000, &mut rng(seed))?
        .without_normals();
    c.normalize_unit_box()?;
    Ok(c)
}

/// The built-in asymmetric shapes.
pub fn builtin_set() -> Result<Group, pnlk_geom::GeomError> {
    let lamp = shapes::cylinder(0.3, 0.06, 24)
        .merge(&shapes::cylinder(0.03, 0.7, 12).translated([0.1, 0.0, 0.35]))
        .merge(&shapes::cone(0.18, 0.25, 16).translated([0.25, 0.1, 0.72]));
    let vehicle = shapes::cuboid([1.0, 0.45, 0.25])
        .merge(&shapes::cuboid([0.45, 0.4, 0.2]).translated([-0.15, 0.0, 0.22]))
        .merge(&shapes::torus(0.09, 0.04, 8, 16).translated([0.32, 0.25, -0.12]))
        .merge(&shapes::torus(0.11, 0.05, 8, 16).translated([-0.32, 0.25, -0.12]))
        .merge(&shapes::sphere(0.06, 6, 10).translated([0.5, -0.15, 0.05]));
    let clouds = [shapes::asymmetric_assembly(), lamp, vehicle]
        .iter()
        .enumerate()
        .map(|(i, m)| dense(m, 100 + i as u64))
        .collect::<Result<_, _>>()?;
    Ok(Group {
        name: "built-in shapes".into(),
        clouds,
    })
}

/// Shapes of the procedural families that training never sees ([`Family::UNSEEN`]), `per_family`
/// of each, dense and in the unit box.
///
/// [`Family::UNSEEN`]: pnlk_data::procedural::Family::UNSEEN
pub fn unseen_set(per_family: usize, seed: u64) -> Result<Group, pnlk_data::DataError> {
    use pnlk_data::Dataset;
    let set = pnlk_data::procedural::ProceduralSet::unseen(per_family, 10_000, seed);
    let clouds = (0..set.len())
        .map(|i| set.get(i).map(|s| s.cloud))
        .collect::<Result<_, _>>()?;
    Ok(Group {
        name: "unseen procedural families".into(),
        clouds,
    })
}

/// A file of the shared data that could not be used, and why.
#[derive(Debug, Clone)]
pub struct Skipped {
    /// The file.
    pub path: PathBuf,
    /// What was wrong with it.
    pub reason: String,
}

/// Real shapes from a `shared/data` folder, where present: the ModelNet40 meshes under
/// `modelnet/` (sorted), and the Stanford bunny and dragon reconstructions; one set each.
/// Files that do not load are returned beside them, with the reason.
pub fn shared_sets(data: &Path) -> (Vec<Group>, Vec<Skipped>) {
    let mut skipped = Vec::new();
    let mut load = |p: &Path| -> Option<PointCloud> {
        let cloud = match pnlk_io::load_mesh(p) {
            Ok(mesh) => dense(&mesh, 7).map_err(|e| e.to_string()),
            Err(e) => Err(e.to_string()),
        };
        cloud
            .inspect_err(|reason| {
                skipped.push(Skipped {
                    path: p.to_path_buf(),
                    reason: reason.clone(),
                })
            })
            .ok()
    };
    let mut meshes: Vec<PathBuf> = std::fs::read_dir(data.join("modelnet"))
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir())
        .flat_map(|d| std::fs::read_dir(d.path()).into_iter().flatten())
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("off")))
        .collect();
    meshes.sort();
    let scans = [
        "stanford_bunny/reconstruction/bun_zipper_res2.ply",
        "stanford_dragon/dragon_vrip_res4.ply",
    ];
    let sets = [
        ("ModelNet40 meshes", meshes),
        (
            "bunny and dragon",
            scans.iter().map(|f| data.join(f)).collect(),
        ),
    ];
    let sets = sets
        .into_iter()
        .filter_map(|(name, files)| {
            let clouds: Vec<PointCloud> = files.iter().filter_map(|f| load(f)).collect();
            (!clouds.is_empty()).then(|| Group {
                name: name.into(),
                clouds,
            })
        })
        .collect();
    (sets, skipped)
}

impl DemoConfig {
    /// The angle experiment's settings for the demo: `trials` pairs per shape and angle,
    /// independently resampled sources.
    pub fn angle_config(&self) -> AngleConfig {
        AngleConfig {
            angles: self.angles.clone(),
            protocols: vec![Protocol::Resample],
            trials: self.trials,
            trials_per_shape: true,
            points: self.points,
            budget: Budget {
                lk_iterations: self.lk_iterations,
                icp_iterations: self.icp_iterations,
                icp_from_centroids: true,
                icp_trim: 0.0,
            },
            seed: self.seed,
            ..AngleConfig::default()
        }
    }
}

/// The methods of the demo: point-to-point ICP, PointNetLK with `net` and the loop `lk`,
/// PointNetLK + ICP, and the learning3d checkpoint in the references' loop when given.
pub fn methods<'a>(
    net: &'a dyn FeatureExtractor,
    lk: LkConfig,
    reference: Option<&'a dyn FeatureExtractor>,
) -> Vec<Method<'a>> {
    let p2p = IcpMethod::PointToPoint;
    let mut methods = vec![
        ("ICP", Kind::Icp(p2p)),
        ("LK", Kind::Lk(net, lk)),
        ("LK+ICP", Kind::LkIcp(net, lk, p2p)),
    ];
    if let Some(r) = reference {
        methods.push(("learning3d", Kind::Lk(r, LkConfig::reference())));
    }
    methods
        .into_iter()
        .map(|(name, kind)| Method {
            name: name.into(),
            kind,
        })
        .collect()
}

/// The demo's data: the unseen procedural families, the built-in shapes, and the shared
/// data's sets when `data` is given (with the files that were skipped).
pub fn sets(
    cfg: &DemoConfig,
    data: Option<&Path>,
) -> Result<(Vec<Group>, Vec<Skipped>), pnlk_data::DataError> {
    let mut sets = vec![unseen_set(cfg.shapes_per_family, cfg.seed)?, builtin_set()?];
    let mut skipped = Vec::new();
    if let Some(dir) = data {
        let (found, s) = shared_sets(dir);
        sets.extend(found);
        skipped = s;
    }
    Ok((sets, skipped))
}

/// Registers every set's pairs at every angle by every method and summarises them per set,
/// angle and method at the paper's thresholds; `tick(done, total)` after each pair.
pub fn run(
    sets: &[Group],
    cfg: &DemoConfig,
    methods: &[Method],
    tick: impl FnMut(usize, usize),
) -> Result<Vec<CellSummary>, pnlk_geom::GeomError> {
    let trials = crate::eval::angle::run(sets, methods, &cfg.angle_config(), tick)?;
    Ok(summarise(&trials, PAPER_THRESHOLDS))
}

/// The demo table: per set and angle, each method's success rate and median rotation error.
pub fn table(methods: &[Method], cells: &[CellSummary]) -> String {
    let mut header = vec!["data", "angle", "pairs"];
    header.extend(methods.iter().map(|m| m.name.as_str()));
    let rows: Vec<Vec<String>> = distinct(
        cells
            .iter()
            .map(|c| (c.group.clone(), c.angle_deg.to_bits())),
    )
    .into_iter()
    .map(|(set, angle)| {
        let of_row: Vec<&CellSummary> = cells
            .iter()
            .filter(|c| c.group == set && c.angle_deg.to_bits() == angle)
            .collect();
        let mut row = vec![
            set.clone(),
            format!("{:.0}°", f64::from_bits(angle)),
            of_row.first().map_or(0, |c| c.count).to_string(),
        ];
        row.extend(methods.iter().map(|m| {
            of_row
                .iter()
                .find(|c| c.method == m.name)
                .map_or("–".into(), |c| {
                    format!(
                        "{:>4.0}% {:>6.2}°",
                        100.0 * c.success_rate,
                        c.median_rotation_deg
                    )
                })
        }));
        row
    })
    .collect();
    crate::report::table(&header, &rows)
}
