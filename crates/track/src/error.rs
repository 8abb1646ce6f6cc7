//! Errors of the tracker.

/// Why the tracker stopped; messages name the frame, file or field.
#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    /// Bad input data (frame sizes, empty first mask, missing depth).
    #[error("{0}")]
    Input(String),
    /// A bad configuration (unknown key, impossible value).
    #[error("configuration: {0}")]
    Config(String),
    /// The pair prior failed (missing file, wrong shapes).
    #[error("pair prior: {0}")]
    Prior(String),
    /// The renderer refused its input.
    #[error(transparent)]
    Splat(#[from] gsgtrack_splat::SplatError),
    /// The structure graph refused an operation.
    #[error(transparent)]
    Structure(#[from] gsgtrack_structure::StructureError),
    /// A pruner failed.
    #[error(transparent)]
    Prune(#[from] gsgtrack_prune::PruneError),
}
