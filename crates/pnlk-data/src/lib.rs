//! Data sets for training and evaluation: procedural CAD-like shapes made by pnlk itself (no
//! download), ModelNet40 for those who have it, and registration [`pairs`] with known ground truth.

pub mod loader;
pub mod modelnet;
pub mod pairs;
pub mod procedural;

use pnlk_geom::PointCloud;

/// One shape of a data set: its points in the unit box and its class.
#[derive(Debug, Clone)]
pub struct Sample {
    /// The points, normalised to the unit box (the reference's OnUnitCube).
    pub cloud: PointCloud,
    /// The class index.
    pub label: usize,
    /// The class name.
    pub class: String,
}

/// A finite, indexable, deterministic set of samples.
pub trait Dataset: Sync {
    /// The number of samples.
    fn len(&self) -> usize;
    /// Whether there are none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The sample at `index` (the same every time).
    fn get(&self, index: usize) -> Result<Sample, DataError>;
    /// The class names, by label.
    fn classes(&self) -> Vec<String>;
}

impl<D: Dataset + ?Sized> Dataset for Box<D> {
    fn len(&self) -> usize {
        (**self).len()
    }
    fn get(&self, index: usize) -> Result<Sample, DataError> {
        (**self).get(index)
    }
    fn classes(&self) -> Vec<String> {
        (**self).classes()
    }
}

/// `n` samples of a set spread evenly over it (every `len / n`-th): a validation subset
/// that covers every category of a set ordered by category.
pub struct Spread<D> {
    /// The whole set.
    pub set: D,
    /// How many to take.
    pub n: usize,
}

impl<D: Dataset> Dataset for Spread<D> {
    fn len(&self) -> usize {
        self.n.min(self.set.len())
    }
    fn get(&self, index: usize) -> Result<Sample, DataError> {
        self.set.get(index * self.set.len() / self.len().max(1))
    }
    fn classes(&self) -> Vec<String> {
        self.set.classes()
    }
}

/// A sample that could not be made or read.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// A file of the data set could not be read.
    #[error("{0}")]
    Io(#[from] pnlk_io::Error),
    /// A shape is degenerate or a parameter is out of range.
    #[error("{0}")]
    Geometry(#[from] pnlk_geom::GeomError),
    /// The data set's layout is not what was expected.
    #[error("{0}")]
    Layout(String),
}
