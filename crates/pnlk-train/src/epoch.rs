//! One pass over a training set in batches, shared by the LK and the classifier trainings:
//! the loader, a step per batch, skipped batches counted and reported, a progress event for
//! each batch.

use crate::engine::Step;
use crate::progress::Event;
use crate::run::TrainError;
use pnlk_data::loader::BatchLoader;
use pnlk_data::{Dataset, Sample};
use std::sync::Arc;

/// How a pass batches its set.
pub(crate) struct Batching {
    /// Samples per batch.
    pub size: usize,
    /// The seed of the shuffle (with the epoch).
    pub seed: u64,
    /// Data worker threads.
    pub workers: usize,
}

/// What a pass gathered.
#[derive(Debug, Default)]
pub(crate) struct Pass {
    /// The sums of the steps' loss terms.
    pub sums: [f64; 3],
    /// Steps taken.
    pub steps: usize,
    /// Batches skipped (each reported by an [`Event::Skipped`]).
    pub skipped: usize,
}

impl Pass {
    /// The mean of loss term `i` over the steps taken.
    pub fn mean(&self, i: usize) -> f64 {
        self.sums[i] / self.steps.max(1) as f64
    }
}

/// Epoch `epoch` (0-based) of `epochs`: shuffles `set` into batches and calls
/// `step(batch index, samples)` on each.
pub(crate) fn pass<D: Dataset + Send + 'static>(
    set: Arc<D>,
    batching: &Batching,
    (epoch, epochs): (usize, usize),
    mut step: impl FnMut(usize, Vec<Sample>) -> Result<Step, TrainError>,
    progress: &mut impl FnMut(Event),
) -> Result<Pass, TrainError> {
    let loader = BatchLoader::new(
        set,
        batching.size,
        epoch as u64,
        batching.seed,
        batching.workers.max(1),
        true,
    );
    let batches = loader.batches();
    let mut p = Pass::default();
    for (bi, batch) in loader.enumerate() {
        match step(bi, batch?)? {
            Step::Done(values) => {
                for (s, v) in p.sums.iter_mut().zip(values) {
                    *s += v;
                }
                p.steps += 1;
                progress(Event::Step {
                    epoch: epoch + 1,
                    epochs,
                    batch: bi + 1,
                    batches,
                    loss: p.mean(0),
                });
            }
            Step::Skipped(reason) => {
                p.skipped += 1;
                progress(Event::Skipped {
                    epoch: epoch + 1,
                    batch: bi + 1,
                    reason,
                });
            }
        }
    }
    Ok(p)
}
