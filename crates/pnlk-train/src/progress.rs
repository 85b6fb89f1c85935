//! What a training run reports as it goes: typed events that the caller renders (the CLI as a
//! progress bar and log lines).

use crate::classifier::ClassifierEpoch;
use crate::train::EpochLog;

/// One thing that happened in a training run.
#[derive(Debug)]
pub enum Event<'a> {
    /// The run continues from its saved state.
    Resumed {
        /// Epochs already done.
        epochs_done: usize,
    },
    /// A training step finished.
    Step {
        /// The epoch (1-based) and the number of epochs.
        epoch: usize,
        epochs: usize,
        /// The batch (1-based) and the number of batches.
        batch: usize,
        batches: usize,
        /// The epoch's mean loss so far.
        loss: f64,
    },
    /// A batch was skipped, the model left unchanged.
    Skipped {
        /// The epoch and batch (1-based).
        epoch: usize,
        batch: usize,
        /// Why (a non-finite loss or gradient, a singular Jacobian).
        reason: String,
    },
    /// A PointNetLK epoch ended (after validation, before its checkpoints are written).
    LkEpoch(&'a EpochLog),
    /// A classifier epoch ended.
    ClassifierEpoch(&'a ClassifierEpoch),
}
