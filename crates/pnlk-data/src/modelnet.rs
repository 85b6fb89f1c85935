//! ModelNet40 in its `<root>/<category>/{train,test}/<category>_NNNN.off` layout, read in place
//! (never written to): the mesh vertices (as the original PointNetLK) or surface samples, the
//! reference's unit-box normalisation and resampling.
//!
//! The HDF5 2048-point variant is not read: no pure-Rust HDF5 reader handles its files, and
//! the C library would make every build depend on a system package.

use super::{DataError, Dataset, Sample};
use pnlk_geom::rng;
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

/// A ModelNet-style tree.
#[derive(Debug, Clone)]
pub struct ModelNetSet {
    files: Vec<(PathBuf, usize)>,
    classes: Vec<String>,
    /// Points per sample (resampled as the reference).
    pub points: usize,
    /// Vertices or surface samples.
    pub source: PointSource,
    /// The seed of the resampling.
    pub seed: u64,
}

impl ModelNetSet {
    /// Lists the `.off` files of `categories` (those present; at least one must be) under
    /// `root` for `split`, sorted by category then file name. Labels follow `categories`.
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
            files,
            classes: categories.iter().map(|c| c.to_string()).collect(),
            points,
            source,
            seed,
        })
    }

    /// The files, with their labels.
    pub fn files(&self) -> &[(PathBuf, usize)] {
        &self.files
    }
}

impl Dataset for ModelNetSet {
    fn len(&self) -> usize {
        self.files.len()
    }

    fn get(&self, index: usize) -> Result<Sample, DataError> {
        let (path, label) = self.files.get(index).ok_or_else(|| {
            DataError::Layout(format!("sample {index} of a set of {}", self.files.len()))
        })?;
        let loaded = pnlk_io::load(path)?;
        let mut r = rng(self.seed.wrapping_add(index as u64 * 104_729));
        let mut cloud = match (self.source, loaded.mesh()) {
            (PointSource::Surface, Some(mesh)) => {
                mesh.sample_surface(self.points, &mut r)?.without_normals()
            }
            _ => loaded.cloud.without_normals(),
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
