//! Batches prepared on worker threads, so training computes while the next batches are made.

use super::{DataError, Dataset, Sample};
use pnlk_geom::rng;
use rand::seq::SliceRandom;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

/// An epoch's batches, made by `workers` threads ahead of use (at most `prefetch` waiting).
/// The order of samples is a seeded shuffle per epoch; batches arrive in order.
pub struct BatchLoader {
    rx: Receiver<(usize, Result<Vec<Sample>, DataError>)>,
    handles: Vec<JoinHandle<()>>,
    next: usize,
    pending: std::collections::BTreeMap<usize, Result<Vec<Sample>, DataError>>,
    batches: usize,
}

impl BatchLoader {
    /// Starts making the batches of epoch `epoch` of `data`: `batch` samples each (the last
    /// one may be smaller unless `drop_last`).
    pub fn new<D: Dataset + Send + 'static>(
        data: Arc<D>,
        batch: usize,
        epoch: u64,
        seed: u64,
        workers: usize,
        drop_last: bool,
    ) -> Self {
        let mut order: Vec<usize> = (0..data.len()).collect();
        order.shuffle(&mut rng(seed ^ epoch.wrapping_mul(0x9E37_79B9_7F4A_7C15)));
        let batch = batch.max(1);
        let mut chunks: Vec<Vec<usize>> = order.chunks(batch).map(|c| c.to_vec()).collect();
        if drop_last && chunks.last().is_some_and(|c| c.len() < batch) {
            chunks.pop();
        }
        let batches = chunks.len();
        let workers = workers.clamp(1, batches.max(1));
        let (tx, rx): (SyncSender<_>, _) = sync_channel(2 * workers);
        let chunks = Arc::new(chunks);
        let handles = (0..workers)
            .map(|w| {
                let (tx, data, chunks) = (tx.clone(), data.clone(), chunks.clone());
                std::thread::spawn(move || {
                    for b in (w..chunks.len()).step_by(workers) {
                        let made: Result<Vec<Sample>, DataError> =
                            chunks[b].iter().map(|&i| data.get(i)).collect();
                        if tx.send((b, made)).is_err() {
                            return; // the loader was dropped
                        }
                    }
                })
            })
            .collect();
        Self {
            rx,
            handles,
            next: 0,
            pending: Default::default(),
            batches,
        }
    }

    /// The number of batches in the epoch.
    pub fn batches(&self) -> usize {
        self.batches
    }
}

impl Iterator for BatchLoader {
    type Item = Result<Vec<Sample>, DataError>;
    fn next(&mut self) -> Option<Self::Item> {
        if self.next >= self.batches {
            return None;
        }
        while !self.pending.contains_key(&self.next) {
            match self.rx.recv() {
                Ok((b, r)) => {
                    self.pending.insert(b, r);
                }
                Err(_) => return Some(Err(DataError::Layout("a data worker stopped".into()))),
            }
        }
        let r = self.pending.remove(&self.next);
        self.next += 1;
        r
    }
}

impl Drop for BatchLoader {
    fn drop(&mut self) {
        // Unblock the workers, then wait for them.
        while self.rx.try_recv().is_ok() {}
        let rx = std::mem::replace(&mut self.rx, sync_channel(1).1);
        drop(rx);
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}
