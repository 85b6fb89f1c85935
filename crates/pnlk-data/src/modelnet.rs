//! ModelNet40, read in place (never written to), in either of its two releases:
//! - the mesh tree `<root>/<category>/{train,test}/<category>_NNNN.off`: the mesh vertices (as
//!   the original PointNetLK) or surface samples;
//! - the 2048-point HDF5 release (`modelnet40_ply_hdf5_2048`, what learning3d and DCP use):
//!   `ply_data_{train,test}N.h5` files, each with `data` (shapes × 2048 × 3, float) and `label`
//!   (shapes × 1), beside `shape_names.txt` (a category per line, by label). Read by
//!   `hdf5-pure`, a pure-Rust reader, so no build needs the C library.
//!
//! Both give the reference's unit-box normalisation and resampling, and the same category
//! halves.

use super::{DataError, Dataset, Sample};
use pnlk_geom::{PointCloud, rng};
use std::path::{Path, PathBuf};

/// The categories the paper trains on (`modelnet40_half1`).
pub const HALF1: [&str; 20] = [
    "airplane",
    "bathtub",
    "bed",
    "bench",
    "bookshelf",
    "bottle",
    "bowl",
    "car",
    "chair",
    "cone",
    "cup",
    "curtain",
    "desk",
    "door",
    "dresser",
    "flower_pot",
    "glass_box",
    "guitar",
    "keyboard",
    "lamp",
];

/// The categories the paper holds out (`modelnet40_half2`).
pub const HALF2: [&str; 20] = [
    "laptop",
    "mantel",
    "monitor",
    "night_stand",
    "person",
    "piano",
    "plant",
    "radio",
    "range_hood",
    "sink",
    "sofa",
    "stairs",
    "stool",
    "table",
    "tent",
    "toilet",
    "tv_stand",
    "vase",
    "wardrobe",
    "xbox",
];

/// Which files of each category.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Split {
    /// `<category>/train/`.
    Train,
    /// `<category>/test/`.
    Test,
    /// The `.off` files directly in `<category>/` (trees without the split folders).
    Flat,
}

/// Where a sample's points come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointSource {
    /// The mesh vertices (the original PointNetLK).
    Vertices,
    /// Area-weighted samples of the surface.
    Surface,
}

/// Where one shape of the set is.
#[derive(Debug, Clone)]
enum Shape {
    /// A mesh file.
    File(PathBuf),
    /// Points read from the HDF5 release.
    Points(std::sync::Arc<Vec<[f32; 3]>>),
}

/// ModelNet40 in either layout (see the module's documentation).
#[derive(Debug, Clone)]
pub struct ModelNetSet {
    shapes: Vec<(Shape, usize)>,
    /// Whether the shapes come from the HDF5 release (points, no meshes).
    hdf5: bool,
    classes: Vec<String>,
    /// Points per sample (resampled as the reference).
    pub points: usize,
    /// Vertices or surface samples.
    pub source: PointSource,
    /// The seed of the resampling.
    pub seed: u64,
}

impl ModelNetSet {
    /// The shapes of `categories` (those present; at least one must be) under `root` for
    /// `split`: the `.off` files sorted by category then file name, or, where `root` holds the
    /// HDF5 release, its shapes in file order (`Split::Flat`: train and test files). Labels
    /// follow `categories`.
    pub fn open(
        root: &Path,
        split: Split,
        categories: &[&str],
        points: usize,
        source: PointSource,
        seed: u64,
    ) -> Result<Self, DataError> {
        if !root.is_dir() {
            return Err(DataError::Layout(format!(
                "{}: not a folder",
                root.display()
            )));
        }
        if root.join("shape_names.txt").is_file() {
            let shapes = read_hdf5_release(root, split, categories)?;
            return Ok(Self {
                shapes,
                hdf5: true,
                classes: categories.iter().map(|c| c.to_string()).collect(),
                points,
                source,
                seed,
            });
        }
        let mut files = Vec::new();
        for (label, cat) in categories.iter().enumerate() {
            let dir = match split {
                Split::Train => root.join(cat).join("train"),
                Split::Test => root.join(cat).join("test"),
                Split::Flat => root.join(cat),
            };
            let Ok(rd) = std::fs::read_dir(&dir) else {
                continue;
            };
            let mut found: Vec<PathBuf> = rd
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("off")))
                .collect();
            found.sort();
            files.extend(found.into_iter().map(|p| (p, label)));
        }
        if files.is_empty() {
            return Err(DataError::Layout(format!(
                "{}: no .off files of the {} categories asked for (expected <root>/<category>/{}/*.off)",
                root.display(),
                categories.len(),
                match split {
                    Split::Train => "train",
                    Split::Test => "test",
                    Split::Flat => ".",
                }
            )));
        }
        Ok(Self {
            shapes: files
                .into_iter()
                .map(|(p, l)| (Shape::File(p), l))
                .collect(),
            hdf5: false,
            classes: categories.iter().map(|c| c.to_string()).collect(),
            points,
            source,
            seed,
        })
    }

    /// The label of each shape, in order.
    pub fn labels(&self) -> Vec<usize> {
        self.shapes.iter().map(|s| s.1).collect()
    }

    /// Whether the shapes come from the HDF5 release (2048 points each, no meshes).
    pub fn is_hdf5(&self) -> bool {
        self.hdf5
    }
}

/// The shapes of `categories` in the HDF5 release under `root`.
fn read_hdf5_release(
    root: &Path,
    split: Split,
    categories: &[&str],
) -> Result<Vec<(Shape, usize)>, DataError> {
    let names_path = root.join("shape_names.txt");
    let names = std::fs::read_to_string(&names_path)
        .map_err(|e| DataError::Layout(format!("{}: {e}", names_path.display())))?;
    let names: Vec<&str> = names
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    // The release's label → our label (the position in `categories`), for those asked for.
    let wanted: Vec<Option<usize>> = names
        .iter()
        .map(|n| categories.iter().position(|c| c == n))
        .collect();
    let prefixes: &[&str] = match split {
        Split::Train => &["ply_data_train"],
        Split::Test => &["ply_data_test"],
        Split::Flat => &["ply_data_train", "ply_data_test"],
    };
    let mut files: Vec<PathBuf> = std::fs::read_dir(root)
        .map_err(|e| DataError::Layout(format!("{}: {e}", root.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            name.ends_with(".h5") && prefixes.iter().any(|pre| name.starts_with(pre))
        })
        .collect();
    // ply_data_train0.h5 … ply_data_train4.h5: train before test, then by name.
    files.sort_by_key(|p| {
        let name = p.file_name().map(|n| n.to_string_lossy().into_owned());
        (!name.as_deref().unwrap_or("").contains("train"), name)
    });
    if files.is_empty() {
        return Err(DataError::Layout(format!(
            "{}: has shape_names.txt but no {}*.h5 files (the modelnet40_ply_hdf5_2048 layout)",
            root.display(),
            prefixes.join("*.h5 or ")
        )));
    }
    let mut shapes = Vec::new();
    for path in &files {
        let bad = |what: String| DataError::Layout(format!("{}: {what}", path.display()));
        let file = hdf5_pure::File::open(path).map_err(|e| bad(e.to_string()))?;
        let dataset = |name: &str| {
            file.dataset(name)
                .map_err(|e| bad(format!("no dataset `{name}` ({e})")))
        };
        let data = dataset("data")?;
        let shape = data.shape().map_err(|e| bad(e.to_string()))?;
        let [count, points, 3] = shape[..] else {
            return Err(bad(format!(
                "`data` has shape {shape:?}, expected shapes × points × 3"
            )));
        };
        let label = dataset("label")?;
        let labels: Vec<i64> = label.read::<i64>().map_err(|e| bad(e.to_string()))?;
        if labels.len() as u64 != count {
            return Err(bad(format!("{} labels for {count} shapes", labels.len())));
        }
        let values: Vec<f32> = data.read::<f32>().map_err(|e| bad(e.to_string()))?;
        let per = points as usize * 3;
        if values.len() != count as usize * per {
            return Err(bad(format!(
                "`data` holds {} values, its shape says {}",
                values.len(),
                count as usize * per
            )));
        }
        for (i, &l) in labels.iter().enumerate() {
            let Some(&ours) = usize::try_from(l).ok().and_then(|l| wanted.get(l)) else {
                return Err(bad(format!(
                    "label {l} of shape {i}, but shape_names.txt names {} categories",
                    names.len()
                )));
            };
            let Some(ours) = ours else { continue };
            let pts: Vec<[f32; 3]> = values[i * per..(i + 1) * per]
                .chunks_exact(3)
                .map(|c| [c[0], c[1], c[2]])
                .collect();
            shapes.push((Shape::Points(std::sync::Arc::new(pts)), ours));
        }
    }
    if shapes.is_empty() {
        return Err(DataError::Layout(format!(
            "{}: none of the {} categories asked for is in the HDF5 files",
            root.display(),
            categories.len()
        )));
    }
    // By category, then in file order, as the mesh tree is.
    shapes.sort_by_key(|s| s.1);
    Ok(shapes)
}

impl Dataset for ModelNetSet {
    fn len(&self) -> usize {
        self.shapes.len()
    }

    fn get(&self, index: usize) -> Result<Sample, DataError> {
        let (shape, label) = self.shapes.get(index).ok_or_else(|| {
            DataError::Layout(format!("sample {index} of a set of {}", self.shapes.len()))
        })?;
        let mut r = rng(self.seed.wrapping_add((index as u64).wrapping_mul(104_729)));
        let mut cloud = match shape {
            Shape::Points(points) => PointCloud::new(points.to_vec()),
            Shape::File(path) => {
                let loaded = pnlk_io::load(path)?;
                match (self.source, loaded.mesh()) {
                    (PointSource::Surface, Some(mesh)) => {
                        mesh.sample_surface(self.points, &mut r)?.without_normals()
                    }
                    _ => loaded.cloud.without_normals(),
                }
            }
        };
        cloud.normalize_unit_box()?;
        let cloud = if self.points > 0 {
            cloud.resample(self.points, &mut r)?
        } else {
            cloud
        };
        Ok(Sample {
            cloud,
            label: *label,
            class: self.classes[*label].clone(),
        })
    }

    fn classes(&self) -> Vec<String> {
        self.classes.clone()
    }
}
