//! Crash-safe recording: samples leave the real-time thread through a lock-free
//! single-producer queue and an ordinary thread writes them as CSV.
//!
//! Guarantees: the header and every complete line are in the file; the writer hands
//! its buffer to the operating system at least every `flush_interval` (100 ms by
//! default), always at line boundaries, so after a SIGKILL every sample up to the
//! last flush is readable by `sismo` and by any CSV reader (at most one flush
//! interval plus the queue is lost). The real-time side never blocks or allocates:
//! a full queue drops the sample and counts it.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Most channels a sample can carry.
pub const MAX_CHANNELS: usize = 24;

/// One recorded tick: `values[..n]` in the order of the header.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Channel values.
    pub values: [f64; MAX_CHANNELS],
}

/// Errors of the recorder.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// The file could not be created or written.
    #[error("recorder: {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Too many or no channels.
    #[error("recorder: {0}")]
    Config(String),
}

/// What the writer did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecorderStats {
    /// Samples written.
    pub written: u64,
    /// Samples dropped because the queue was full.
    pub dropped: u64,
    /// Flushes to the operating system.
    pub flushes: u64,
}

/// The real-time side of a recorder.
pub struct Recorder {
    producer: rtrb::Producer<Sample>,
    channels: usize,
    dropped: Arc<AtomicU64>,
    writer: Option<JoinHandle<Result<(u64, u64), RecorderError>>>,
    path: PathBuf,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .finish()
    }
}

impl Recorder {
    /// Creates `path`, writes the header line and starts the writer thread.
    /// `capacity` samples fit in the queue (a few seconds of data is plenty).
    pub fn start(
        path: &Path,
        header: &[&str],
        capacity: usize,
        flush_interval: Duration,
    ) -> Result<Self, RecorderError> {
        if header.is_empty() || header.len() > MAX_CHANNELS {
            return Err(RecorderError::Config(format!(
                "{} channels requested; 1 to {MAX_CHANNELS} are supported",
                header.len()
            )));
        }
        let io = |source| RecorderError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = File::create(path).map_err(io)?;
        let mut w = BufWriter::with_capacity(1 << 16, file);
        writeln!(w, "{}", header.join(",")).map_err(io)?;
        w.flush().map_err(io)?;
        let (producer, mut consumer) = rtrb::RingBuffer::<Sample>::new(capacity.max(16));
        let n = header.len();
        let dropped = Arc::new(AtomicU64::new(0));
        let p = path.to_path_buf();
        let writer = std::thread::Builder::new()
            .name("sismo-recorder".into())
            .spawn(move || -> Result<(u64, u64), RecorderError> {
                let io = |source| RecorderError::Io {
                    path: p.clone(),
                    source,
                };
                let mut written = 0u64;
                let mut flushes = 0u64;
                let mut last = Instant::now();
                let mut line = String::with_capacity(32 * MAX_CHANNELS);
                loop {
                    let mut got = false;
                    while let Ok(s) = consumer.pop() {
                        got = true;
                        line.clear();
                        for (i, v) in s.values[..n].iter().enumerate() {
                            if i > 0 {
                                line.push(',');
                            }
                            use std::fmt::Write as _;
                            let _ = write!(line, "{v}");
                        }
                        line.push('\n');
                        w.write_all(line.as_bytes()).map_err(io)?;
                        written += 1;
                        if last.elapsed() >= flush_interval {
                            w.flush().map_err(io)?;
                            flushes += 1;
                            last = Instant::now();
                        }
                    }
                    if last.elapsed() >= flush_interval {
                        w.flush().map_err(io)?;
                        flushes += 1;
                        last = Instant::now();
                    }
                    if consumer.is_abandoned() && consumer.is_empty() {
                        w.flush().map_err(io)?;
                        return Ok((written, flushes + 1));
                    }
                    if !got {
                        std::thread::sleep(Duration::from_millis(2));
                    }
                }
            })
            .map_err(|e| RecorderError::Io {
                path: path.to_path_buf(),
                source: e,
            })?;
        Ok(Recorder {
            producer,
            channels: n,
            dropped,
            writer: Some(writer),
            path: path.to_path_buf(),
        })
    }

    /// Queues one sample (`values.len()` must equal the header's). Never blocks,
    /// never allocates; returns false (and counts it) if the queue is full.
    #[inline]
    pub fn push(&mut self, values: &[f64]) -> bool {
        let mut s = Sample {
            values: [0.0; MAX_CHANNELS],
        };
        let n = values.len().min(self.channels);
        s.values[..n].copy_from_slice(&values[..n]);
        match self.producer.push(s) {
            Ok(()) => true,
            Err(_) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Stops the writer after it has written everything queued.
    pub fn finish(mut self) -> Result<RecorderStats, RecorderError> {
        let dropped = self.dropped.load(Ordering::Relaxed);
        let handle = self.writer.take();
        drop(self.producer);
        match handle.map(|h| h.join()) {
            Some(Ok(Ok((written, flushes)))) => Ok(RecorderStats {
                written,
                dropped,
                flushes,
            }),
            Some(Ok(Err(e))) => Err(e),
            _ => Err(RecorderError::Config("the writer thread panicked".into())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_pushed_sample_is_written_in_order() {
        let dir = std::env::temp_dir().join(format!("sismo-rec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("rec.csv");
        let mut r = Recorder::start(&path, &["k", "x"], 1024, Duration::from_millis(20)).unwrap();
        for k in 0..5000 {
            while !r.push(&[k as f64, 0.5 * k as f64]) {
                std::thread::sleep(Duration::from_micros(50));
            }
        }
        let stats = r.finish().unwrap();
        assert_eq!(stats.written, 5000);
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "k,x");
        assert_eq!(lines.len(), 5001);
        for (k, l) in lines[1..].iter().enumerate() {
            let v: Vec<f64> = l.split(',').map(|c| c.parse().unwrap()).collect();
            assert_eq!(v, vec![k as f64, 0.5 * k as f64]);
        }
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn bad_configuration_is_refused() {
        let p = std::env::temp_dir().join("sismo-rec-none.csv");
        assert!(Recorder::start(&p, &[], 16, Duration::from_millis(10)).is_err());
        let many = ["c"; MAX_CHANNELS + 1];
        assert!(Recorder::start(&p, &many, 16, Duration::from_millis(10)).is_err());
        assert!(
            Recorder::start(
                Path::new("/nonexistent-dir/x.csv"),
                &["a"],
                16,
                Duration::from_millis(10)
            )
            .is_err()
        );
    }
}
