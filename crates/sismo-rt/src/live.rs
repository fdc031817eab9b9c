//! The live feed: the loop's rows handed to a viewer (the dashboard) through a
//! lock-free single-producer queue, as the recorder does.
//!
//! The real-time side never waits for the viewer: a full queue (a viewer that does
//! not keep up, or none at all) loses the row for the viewer and counts it, and the
//! tick goes on. The recording is not affected: [`LiveSink::push`] always reports
//! success, so a lost live row is never counted as a dropped recorder row.

use crate::recorder::{MAX_CHANNELS, Sample};
use crate::rt::Sink;
use crate::safety::SafetyLimits;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// The real-time side of the live feed.
pub struct LiveSink {
    producer: rtrb::Producer<Sample>,
    lost: Arc<AtomicU64>,
}

/// The viewer's side of the live feed.
pub struct LiveFeed {
    consumer: rtrb::Consumer<Sample>,
    lost: Arc<AtomicU64>,
}

impl std::fmt::Debug for LiveSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveSink").finish_non_exhaustive()
    }
}

impl std::fmt::Debug for LiveFeed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveFeed").finish_non_exhaustive()
    }
}

/// A live feed with room for `capacity` rows (at least 16).
///
/// ```
/// use sismo_rt::live::live_feed;
/// use sismo_rt::rt::Sink;
/// let (mut sink, mut feed) = live_feed(16);
/// for k in 0..20 {
///     assert!(sink.push(&[k as f64, 1.0]));
/// }
/// assert_eq!(feed.lost(), 4);
/// assert_eq!(feed.pop().unwrap()[..2], [0.0, 1.0]);
/// ```
pub fn live_feed(capacity: usize) -> (LiveSink, LiveFeed) {
    let (producer, consumer) = rtrb::RingBuffer::<Sample>::new(capacity.max(16));
    let lost = Arc::new(AtomicU64::new(0));
    (
        LiveSink {
            producer,
            lost: Arc::clone(&lost),
        },
        LiveFeed { consumer, lost },
    )
}

impl LiveSink {
    /// Rows lost because the queue was full.
    pub fn lost(&self) -> u64 {
        self.lost.load(Ordering::Relaxed)
    }
}

impl Sink for LiveSink {
    /// Hands the row to the viewer if there is room, else counts it as lost. Never
    /// blocks, never allocates, always `true`.
    #[inline]
    fn push(&mut self, row: &[f64]) -> bool {
        let n = row.len().min(MAX_CHANNELS);
        let mut s = Sample {
            values: [f64::NAN; MAX_CHANNELS],
        };
        s.values[..n].copy_from_slice(&row[..n]);
        if self.producer.push(s).is_err() {
            self.lost.fetch_add(1, Ordering::Relaxed);
        }
        true
    }
}

impl LiveFeed {
    /// The oldest row not yet taken (all [`MAX_CHANNELS`] values; channels past the
    /// row's length are NaN).
    pub fn pop(&mut self) -> Option<[f64; MAX_CHANNELS]> {
        self.consumer.pop().ok().map(|s| s.values)
    }

    /// Rows lost because the queue was full.
    pub fn lost(&self) -> u64 {
        self.lost.load(Ordering::Relaxed)
    }
}

/// A viewer of runs (the dashboard): told when each run begins and ends, and fed
/// its rows through a [`LiveSink`] while it runs. Only `sink` is reached from the
/// loop; `begin` and `end` are called around it, off the real-time path.
pub trait LiveView {
    /// A run named `what` ("iteration 2", "identification", a controller's name) of
    /// `ticks` ticks at `fs` Hz is about to start under `limits`.
    fn begin(&mut self, what: &str, fs: f64, ticks: usize, limits: &SafetyLimits);
    /// Where the loop hands its rows.
    fn sink(&mut self) -> &mut LiveSink;
    /// The run ended: `result` is "completed" or the reason it stopped.
    fn end(&mut self, result: &str);
}
