//! Errors of geometric operations.

/// What went wrong in a geometric operation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeomError {
    /// The operation needs at least one point.
    #[error("the point cloud is empty")]
    EmptyCloud,
    /// A coordinate is NaN or infinite.
    #[error("point {index} has a non-finite coordinate {value:?}")]
    NonFinite { index: usize, value: [f32; 3] },
    /// Normals were given, but not one per point.
    #[error("{normals} normals given for {points} points")]
    NormalCount { points: usize, normals: usize },
    /// A face refers to a vertex that does not exist.
    #[error("face {face} refers to vertex {vertex}, but the mesh has {vertices} vertices")]
    FaceIndex {
        face: usize,
        vertex: u32,
        vertices: usize,
    },
    /// The mesh has no triangle of positive area to sample from.
    #[error("the mesh has no triangle with positive area")]
    DegenerateMesh,
    /// All points coincide, so the cloud has no extent to normalise by.
    #[error("the point cloud has zero extent (all points coincide)")]
    ZeroExtent,
    /// A cloud's points span too few dimensions for the operation ([`crate::cloud::Spread`]).
    #[error("the {what}'s points {}", spread.describe())]
    Degenerate {
        what: &'static str,
        spread: crate::cloud::Spread,
    },
    /// A 4×4 matrix is not a rigid transform.
    #[error("not a rigid transform: {0}")]
    NotRigid(String),
    /// Fewer points than the operation needs.
    #[error("the {what} has {points} points; at least {needed} are needed")]
    TooFewPoints {
        what: &'static str,
        points: usize,
        needed: usize,
    },
    /// A parameter is out of its range.
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
}
