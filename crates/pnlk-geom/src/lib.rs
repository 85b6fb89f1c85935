//! Geometry for pnlk: SO(3)/SE(3) with the PointNetLK reference conventions, point clouds,
//! triangle meshes, sampling, perturbations, the partial-visibility sensor model and
//! nearest-neighbour search. No machine learning and no file I/O live here.
//!
//! Conventions (see `conventions.md` of the project): points are rows `(x, y, z)` stored as
//! `[f32; 3]`, transforms act as `p' = R·p + t` and are kept in `f64`; a twist is
//! `ξ = (ω1, ω2, ω3, v1, v2, v3)`, rotation first.

pub mod cloud;
pub mod error;
pub mod knn;
pub mod mesh;
pub mod metrics;
pub mod normals;
pub mod partial;
pub mod perturb;
pub mod se3;
pub mod shapes;
pub mod so3;

pub use cloud::{BoundingBox, PointCloud, Spread, UnitBox, centroid};
pub use error::GeomError;
pub use knn::NearestNeighbors;
pub use mesh::TriangleMesh;
pub use se3::{Se3, Twist};

/// The seeded random generator used throughout pnlk, so that every seeded operation gives the
/// same result on every machine.
pub type SeededRng = rand_chacha::ChaCha8Rng;

/// A [`SeededRng`] from a `u64` seed.
pub fn rng(seed: u64) -> SeededRng {
    use rand::SeedableRng;
    SeededRng::seed_from_u64(seed)
}
