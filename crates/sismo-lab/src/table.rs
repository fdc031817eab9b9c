//! The table a procedure works on: the digital twin, run offline in lock-step, or
//! any [`Io`] (the twin in-process, a rig over UDP) run in real time by the loop.

use crate::LabError;
use crate::design::RigSource;
use crate::realtime::{Played, RtPlay, play_realtime};
use sismo_core::plant::{LimitParams, RigParams, Twin};
use sismo_core::sensing::SensingPath;
use sismo_rt::controller::Controller;
use sismo_rt::io::Io;
use sismo_rt::live::LiveView;
use sismo_rt::offline::{RunRecord, run_twin};
use sismo_rt::rt::RtConfig;
use sismo_rt::safety::{OverrunPolicy, SafetyLimits};
use sismo_rt::timing::WaitMode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// A table to play tests on.
pub trait Table {
    /// Sample rate, Hz.
    fn fs(&self) -> f64;
    /// The rig's declared limits (stroke, velocity, acceleration).
    fn limits(&self) -> LimitParams;
    /// What it is, for the design file.
    fn source(&self) -> RigSource;
    /// The twin's physical parameters — only when the table *is* the twin, for the
    /// model-based TVC tuning; a rig returns `None` and is tuned from measurements.
    fn twin_params(&self) -> Option<&RigParams>;
    /// The cylinder's piston area from the rig file's declared geometry, m²: the
    /// friction test turns chamber pressures into force with it (and reads nothing
    /// else of the rig's physics).
    fn piston_area_m2(&self) -> f64;
    /// The sensing path from the platform to the accelerometer the rig file declares
    /// (anti-alias filter; the joint when the accelerometer is on the rod).
    fn sensing_path(&self) -> SensingPath;
    /// The table as a twin that may be cloned and played offline, side by side on
    /// several cores: the twin itself returns `Some`; a rig, or any table whose
    /// play is its own, returns `None` and its tests are played one after the
    /// other.
    fn offline_twin(&self) -> Option<TwinTable>;
    /// Plays the controller's whole run and returns the record. `noise_seed` seeds
    /// the twin's sensor noise (a rig ignores it); `what` names the test in progress
    /// lines.
    fn play(
        &mut self,
        ctrl: &mut dyn Controller,
        noise_seed: u64,
        what: &str,
    ) -> Result<RunRecord, LabError>;
}

/// The twin, offline: lock-step, as fast as the machine goes.
#[derive(Debug, Clone)]
pub struct TwinTable {
    /// The rig.
    pub params: RigParams,
    /// The rig file, or "embedded default".
    pub description: String,
}

impl Table for TwinTable {
    fn fs(&self) -> f64 {
        self.params.simulation.sample_rate_hz
    }
    fn limits(&self) -> LimitParams {
        self.params.limits.clone()
    }
    fn source(&self) -> RigSource {
        RigSource {
            io: "twin".into(),
            description: self.description.clone(),
            params: Some(self.params.clone()),
        }
    }
    fn twin_params(&self) -> Option<&RigParams> {
        Some(&self.params)
    }
    fn offline_twin(&self) -> Option<TwinTable> {
        Some(self.clone())
    }
    fn piston_area_m2(&self) -> f64 {
        self.params.piston_area()
    }
    fn sensing_path(&self) -> SensingPath {
        SensingPath::from_rig(&self.params)
    }
    fn play(
        &mut self,
        ctrl: &mut dyn Controller,
        noise_seed: u64,
        _what: &str,
    ) -> Result<RunRecord, LabError> {
        let mut twin = Twin::new(&self.params, noise_seed)
            .map_err(|e| LabError::Settings(format!("rig: {e}")))?;
        let rec = run_twin(&mut twin, ctrl);
        if twin.diverged() {
            return Err(LabError::Table(
                "the twin diverged (a state became non-finite); check the rig file".into(),
            ));
        }
        Ok(rec)
    }
}

/// Any [`Io`] in real time: the loop paced by the clock under the safety
/// supervisor (soft start, controlled abort), the record kept in memory.
pub struct RtTable<'a> {
    /// The boundary.
    pub io: &'a mut dyn Io,
    /// The rig's declared limits and sensor ranges (from its rig file; its physics
    /// and sample rate are not used: the io's rate counts the safety ramps).
    pub params: RigParams,
    /// What the io is (`udp://…`, `twin`).
    pub io_name: String,
    /// Ask for SCHED_FIFO, locked memory and pinning.
    pub realtime: bool,
    /// Print a progress line to stderr every few seconds.
    pub progress: bool,
    /// The operator's stop request.
    pub stop: Arc<AtomicBool>,
    /// What a loop overrun does (abort on a real table).
    pub overruns: OverrunPolicy,
    /// A live view (the dashboard) fed every run's rows, if one is open.
    pub view: Option<&'a mut dyn LiveView>,
    /// How each tick waits for its deadline.
    pub wait: WaitMode,
}

impl Table for RtTable<'_> {
    fn offline_twin(&self) -> Option<TwinTable> {
        None
    }
    fn fs(&self) -> f64 {
        self.io.fs()
    }
    fn limits(&self) -> LimitParams {
        self.params.limits.clone()
    }
    fn source(&self) -> RigSource {
        RigSource {
            io: self.io_name.clone(),
            description: format!("rig at {}", self.io_name),
            // What its rig file declares: a later play compares its own table with it.
            params: Some(self.params.clone()),
        }
    }
    fn twin_params(&self) -> Option<&RigParams> {
        None
    }
    fn piston_area_m2(&self) -> f64 {
        self.params.piston_area()
    }
    fn sensing_path(&self) -> SensingPath {
        SensingPath::from_rig(&self.params)
    }
    fn play(
        &mut self,
        ctrl: &mut dyn Controller,
        _noise_seed: u64,
        what: &str,
    ) -> Result<RunRecord, LabError> {
        let fs = self.io.fs();
        let limits = SafetyLimits {
            overruns: self.overruns,
            ..SafetyLimits::for_rig_at(&self.params, fs)
        };
        let total = ctrl.ticks() as f64 / fs;
        let done = Arc::new(AtomicBool::new(false));
        let printer = self.progress.then(|| {
            let done = Arc::clone(&done);
            let what = what.to_string();
            std::thread::spawn(move || {
                let t0 = Instant::now();
                let mut next = 5.0;
                while !done.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(100));
                    let t = t0.elapsed().as_secs_f64();
                    if t >= next {
                        eprintln!("[{what}] {t:.0} s of {total:.0} s");
                        next += 5.0;
                    }
                }
            })
        });
        let cfg = RtConfig {
            period: Duration::from_secs_f64(1.0 / fs),
            realtime: self.realtime,
            priority: 80,
            wait: self.wait,
        };
        let Played { report, memory } = play_realtime(
            self.io,
            ctrl,
            what,
            RtPlay {
                cfg,
                limits,
                stop: &self.stop,
            },
            self.view.as_deref_mut().map(|v| v as &mut dyn LiveView),
            None,
        );
        done.store(true, Ordering::Relaxed);
        if let Some(h) = printer {
            let _ = h.join();
        }
        if let Some(why) = report.abort_text() {
            return Err(LabError::Aborted(format!(
                "{what}: controlled abort: {why}"
            )));
        }
        Ok(memory.to_record(ctrl.lead()))
    }
}
