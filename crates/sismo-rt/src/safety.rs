//! Safety: soft start, supervision of every tick, and a controlled abort.
//!
//! The supervisor watches the measurements, the command and the timing each tick.
//! On a fault it records the cause and the loop ramps the reference down to zero
//! (the TVC then holds the table near its position) and keeps the loop closed for a
//! hold time before it stops with the valve command at zero. A fault of the I/O
//! itself (the rig is gone) stops at once: the rig side must close its valve on a
//! lost link (see docs/udp-protocol.md).

use crate::io::IoFault;
use crate::timing::Wake;
use sismo_core::plant::{Measurement, RigParams};

/// How far beyond the rig's declared limits the supervisor lets the motion go before
/// it aborts: the software stroke limit plus 5 %, 1.25 × the velocity and 1.5 × the
/// acceleration limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AbortBand {
    /// Factor on the stroke limit.
    pub stroke: f64,
    /// Factor on the velocity limit.
    pub velocity: f64,
    /// Factor on the acceleration limit.
    pub accel: f64,
}

/// The band [`SafetyLimits::for_rig`] uses.
pub const ABORT_BAND: AbortBand = AbortBand {
    stroke: 1.05,
    velocity: 1.25,
    accel: 1.5,
};

/// Thresholds of the supervisor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyLimits {
    /// Measured displacement beyond which the run aborts, m.
    pub stroke_m: f64,
    /// Measured acceleration beyond which the run aborts, m/s².
    pub accel_m_s2: f64,
    /// Synthesised velocity beyond which the run aborts, m/s.
    pub velocity_m_per_s: f64,
    /// Full scale of the accelerometer channel (a reading there is out of range), m/s².
    pub accel_full_scale: f64,
    /// Full scale of the displacement channel, m.
    pub disp_full_scale: f64,
    /// Consecutive saturated valve commands that abort.
    pub max_saturated_ticks: u32,
    /// Consecutive identical accelerometer readings (while the reference moves) that
    /// mean a stuck sensor.
    pub stuck_ticks: u32,
    /// Consecutive identical displacement or pressure readings, while the
    /// displacement reference moves by more than [`STUCK_SPAN_M`], that mean a
    /// stuck sensor (shorter than `stuck_ticks`: a frozen displacement sensor makes
    /// the displacement loop run away within a fraction of a second).
    pub still_ticks: u32,
    /// Consecutive loop overruns that abort.
    pub max_consecutive_overruns: u32,
    /// Fraction of overrun ticks (after one second) that aborts.
    pub max_overrun_fraction: f64,
    /// What an overrun does: abort (a real table) or only count (a twin that steps
    /// once per command, whose physics do not run on the wall clock).
    pub overruns: OverrunPolicy,
    /// Ticks per second (for the overrun fraction).
    pub ticks_per_second: usize,
    /// Soft-start ramp of the reference, ticks.
    pub ramp_in_ticks: usize,
    /// Ramp-down of the reference after an abort, ticks.
    pub ramp_out_ticks: usize,
    /// Closed-loop hold at zero reference after the ramp-down, ticks.
    pub hold_ticks: usize,
    /// The tracking-error envelope, if set: after the soft start, the run aborts
    /// when the error's RMS over the last half second (exponentially weighted)
    /// exceeds this many times the reference's RMS over the same time plus
    /// [`ENVELOPE_FLOOR_M_S2`] — a run gone wrong while every absolute limit holds.
    pub error_band: Option<f64>,
}

/// What the tracking-error envelope allows on top of `error_band × reference RMS`,
/// m/s² (0.02 g: noise and a still table never trip it).
pub const ENVELOPE_FLOOR_M_S2: f64 = 0.196_133;

impl SafetyLimits {
    /// Limits from a rig: the software stroke limit plus 5 %, 1.25 × the velocity and
    /// 1.5 × the acceleration limit, the sensors' full scales, 0.2 s of saturated
    /// command, 0.5 s of a stuck accelerometer and 50 ms of a stuck displacement or
    /// pressure sensor (at least 5 ticks), 5 ms of consecutive overruns (at least 5
    /// ticks) or 1 % of ticks overrun, 0.5 s soft start, 0.2 s ramp-down, 0.5 s hold.
    pub fn for_rig(p: &RigParams) -> Self {
        SafetyLimits::for_rig_at(p, p.simulation.sample_rate_hz)
    }

    /// [`SafetyLimits::for_rig`] with the times counted in ticks of `fs` — the rate
    /// the rig actually runs at, which over UDP the rig announces.
    pub fn for_rig_at(p: &RigParams, fs: f64) -> Self {
        SafetyLimits {
            stroke_m: ABORT_BAND.stroke * p.limits.stroke_m,
            accel_m_s2: ABORT_BAND.accel * p.limits.accel_m_s2,
            velocity_m_per_s: ABORT_BAND.velocity * p.limits.velocity_m_per_s,
            accel_full_scale: p.sensors.accel_range_m_s2,
            disp_full_scale: p.sensors.disp_range_m,
            max_saturated_ticks: (0.2 * fs) as u32,
            stuck_ticks: (0.5 * fs) as u32,
            still_ticks: ((0.05 * fs) as u32).max(5),
            // 5 ms without a fresh command, at least 5 ticks.
            max_consecutive_overruns: ((0.005 * fs) as u32).max(5),
            max_overrun_fraction: 0.01,
            overruns: OverrunPolicy::Abort,
            ticks_per_second: fs as usize,
            ramp_in_ticks: (0.5 * fs) as usize,
            ramp_out_ticks: (0.2 * fs) as usize,
            hold_ticks: (0.5 * fs) as usize,
            error_band: None,
        }
    }
}

impl SafetyLimits {
    /// The most ticks the loop can take for a run of `ticks`: an abort on the last
    /// tick still ramps down and holds (`ramp_out_ticks + hold_ticks`, plus the two
    /// ticks that change phase).
    pub fn max_run_ticks(&self, ticks: usize) -> usize {
        ticks + self.ramp_out_ticks + self.hold_ticks + 2
    }
}

/// What the supervisor does with loop overruns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OverrunPolicy {
    /// Abort after too many consecutive overruns or too large a fraction of them:
    /// a late command on a real table is an uncontrolled valve for that time.
    #[default]
    Abort,
    /// Count them (the summary reports them) and go on. Only for a twin, in-process
    /// or served over UDP, which advances one step per command whenever it comes;
    /// on a loaded desktop the tracking is then still exactly the lock-step one.
    Record,
}

impl OverrunPolicy {
    /// From its name, `abort` or `record`.
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "abort" => Some(OverrunPolicy::Abort),
            "record" => Some(OverrunPolicy::Record),
            _ => None,
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            OverrunPolicy::Abort => "abort",
            OverrunPolicy::Record => "record",
        }
    }
}

/// Why a run was aborted.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Abort {
    /// Displacement beyond the stroke limit.
    #[error("stroke limit: measured displacement {0:.4} m")]
    Stroke(f64),
    /// Velocity beyond its limit.
    #[error("velocity limit: synthesised velocity {0:.3} m/s")]
    Velocity(f64),
    /// Acceleration beyond its limit.
    #[error("acceleration limit: measured {0:.2} m/s²")]
    Acceleration(f64),
    /// A sensor read NaN or infinity.
    #[error("sensor fault: {0} is not a number")]
    SensorNonFinite(&'static str),
    /// A sensor reads its full scale.
    #[error("sensor fault: {0} out of range ({1})")]
    SensorRange(&'static str, f64),
    /// A sensor repeats one value.
    #[error("sensor fault: {0} stuck at {1} for {2} ticks")]
    SensorStuck(&'static str, f64, u32),
    /// The valve command stayed saturated.
    #[error("drive limit: valve command saturated for {0} ticks")]
    Saturation(u32),
    /// The loop missed its deadlines (consecutive, or too often).
    #[error("loop overruns: {0} consecutive ticks missed their period, {1} in all")]
    Overruns(u32, u64),
    /// The I/O failed.
    #[error("I/O fault: {0}")]
    Io(IoFault),
    /// The tracking error left its envelope.
    #[error(
        "tracking error: its RMS over the last 0.5 s reached {0:.3} m/s², beyond the envelope of {1:.3} m/s²"
    )]
    TrackingError(f64, f64),
    /// The operator asked to stop.
    #[error("operator stop")]
    Operator,
}

impl Abort {
    /// A stable machine-readable name of the cause (for summary files).
    pub fn kind(&self) -> &'static str {
        match self {
            Abort::Stroke(_) => "stroke",
            Abort::Velocity(_) => "velocity",
            Abort::Acceleration(_) => "acceleration",
            Abort::SensorNonFinite(_) => "sensor_non_finite",
            Abort::SensorRange(..) => "sensor_range",
            Abort::SensorStuck(..) => "sensor_stuck",
            Abort::Saturation(_) => "saturation",
            Abort::Overruns(..) => "overruns",
            Abort::Io(IoFault::Timeout { .. }) => "io_timeout",
            Abort::Io(IoFault::LossRate { .. }) => "io_loss_rate",
            Abort::Io(IoFault::Disconnected) => "io_disconnected",
            Abort::Io(IoFault::LinkQuality { .. }) => "io_link_quality",
            Abort::TrackingError(..) => "tracking_error",
            Abort::Operator => "operator",
        }
    }
}

/// Where the run is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Running the test.
    Running,
    /// Ramping the reference down after an abort (ticks left).
    RampDown(usize),
    /// Holding at zero reference (ticks left).
    Hold(usize),
    /// Done: command zero, stop.
    Stopped,
}

impl Phase {
    /// The phase as recorded in the `safety_phase` channel: 0 running, 1 ramp-down,
    /// 2 hold, 3 stopped.
    pub fn code(self) -> u8 {
        match self {
            Phase::Running => 0,
            Phase::RampDown(_) => 1,
            Phase::Hold(_) => 2,
            Phase::Stopped => 3,
        }
    }

    /// The name of a [`Phase::code`] ("running", "ramp-down", "hold", "stopped"),
    /// "unknown" for any other number.
    pub fn code_name(code: f64) -> &'static str {
        match code as i64 {
            0 => "running",
            1 => "ramp-down",
            2 => "hold",
            3 => "stopped",
            _ => "unknown",
        }
    }
}

/// How far the displacement reference must move while a sensor repeats one value
/// before that sensor is called stuck, m. A table that follows its reference by a
/// millimetre changes every displacement and pressure reading it has.
pub const STUCK_SPAN_M: f64 = 1e-3;

/// One sensor's run of identical readings, and how far the displacement reference
/// moved meanwhile.
#[derive(Debug, Clone, Copy, Default)]
struct StuckWatch {
    last: f64,
    ticks: u32,
    lo: f64,
    hi: f64,
}

impl StuckWatch {
    /// Takes this tick's reading; returns the run's length when the sensor has
    /// repeated it for `ticks` ticks while the reference moved by [`STUCK_SPAN_M`].
    fn push(&mut self, value: f64, x_ref: f64, ticks: u32) -> Option<u32> {
        if !value.is_finite() || !x_ref.is_finite() {
            // Not reported by this rig (NaN), or a fault caught elsewhere.
            self.ticks = 0;
            self.last = value;
            return None;
        }
        if value == self.last && self.ticks > 0 {
            self.ticks += 1;
            self.lo = self.lo.min(x_ref);
            self.hi = self.hi.max(x_ref);
        } else {
            self.last = value;
            self.ticks = 1;
            self.lo = x_ref;
            self.hi = x_ref;
        }
        (self.ticks >= ticks && self.hi - self.lo > STUCK_SPAN_M).then_some(self.ticks)
    }
}

/// What the controller says of a tick that the supervisor watches.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Observed {
    /// The controller's velocity estimate, m/s.
    pub velocity: f64,
    /// The acceleration it tracks (scaled as the supervisor asked), m/s².
    pub reference: f64,
    /// Its displacement reference, m.
    pub x_ref: f64,
    /// True when its command was clamped.
    pub saturated: bool,
}

impl Observed {
    /// From a controller's tick run at reference scale `scale`.
    pub fn of(tick: &crate::controller::Tick, scale: f64) -> Self {
        Observed {
            velocity: tick.v_hat,
            reference: scale * tick.reference,
            x_ref: tick.x_ref,
            saturated: tick.saturated,
        }
    }
}

/// Per-tick supervision state. Allocation-free.
#[derive(Debug, Clone)]
pub struct Supervisor {
    limits: SafetyLimits,
    phase: Phase,
    abort: Option<(Abort, usize)>,
    scale_at_abort: f64,
    saturated: u32,
    stuck: u32,
    last_accel: f64,
    /// The displacement sensor and the two pressure transducers, watched for a
    /// repeated value while the table is asked to move.
    still: [StuckWatch; 3],
    consecutive_overruns: u32,
    overruns: u64,
    /// Exponentially weighted mean squares of the tracking error and the reference.
    err2: f64,
    ref2: f64,
}

impl Supervisor {
    /// A supervisor with these limits.
    pub fn new(limits: SafetyLimits) -> Self {
        Supervisor {
            limits,
            phase: Phase::Running,
            abort: None,
            scale_at_abort: 1.0,
            saturated: 0,
            stuck: 0,
            last_accel: f64::NAN,
            still: [StuckWatch::default(); 3],
            consecutive_overruns: 0,
            overruns: 0,
            err2: 0.0,
            ref2: 0.0,
        }
    }

    /// The first abort and the tick it happened at.
    pub fn abort(&self) -> Option<(Abort, usize)> {
        self.abort
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Reference scale for tick `k`: the soft-start ramp while running, then the
    /// ramp-down and hold after an abort.
    pub fn reference_scale(&self, k: usize) -> f64 {
        match self.phase {
            Phase::Running => {
                if self.limits.ramp_in_ticks == 0 {
                    1.0
                } else {
                    (k as f64 / self.limits.ramp_in_ticks as f64).min(1.0)
                }
            }
            Phase::RampDown(left) => {
                self.scale_at_abort * left as f64 / self.limits.ramp_out_ticks.max(1) as f64
            }
            Phase::Hold(_) | Phase::Stopped => 0.0,
        }
    }

    /// Starts the controlled abort (first cause wins). An I/O fault stops at once.
    pub fn trip(&mut self, why: Abort, k: usize) {
        if self.abort.is_some() {
            return;
        }
        self.scale_at_abort = self.reference_scale(k);
        self.abort = Some((why, k));
        self.phase = if matches!(why, Abort::Io(_)) {
            Phase::Stopped
        } else {
            Phase::RampDown(self.limits.ramp_out_ticks)
        };
    }

    /// Checks one tick from the measurement, what the controller said of it
    /// (`o`), how late the tick woke and whether a stop was asked; returns the
    /// phase to run in.
    ///
    /// Stuck sensors: the accelerometer when it repeats one value for
    /// `stuck_ticks` while the reference asks for motion; the displacement sensor
    /// and each pressure transducer the rig reports when one repeats a value for
    /// `still_ticks` while the displacement reference moves by more than
    /// [`STUCK_SPAN_M`] (a still table reads still, and is not stuck).
    pub fn check(
        &mut self,
        k: usize,
        m: &Measurement,
        o: Observed,
        wake: Wake,
        stop: bool,
    ) -> Phase {
        let Observed {
            velocity,
            reference,
            x_ref,
            saturated,
        } = o;
        let l = self.limits;
        if velocity.abs() > l.velocity_m_per_s {
            self.trip(Abort::Velocity(velocity), k);
        }
        if stop {
            self.trip(Abort::Operator, k);
        }
        if !m.accel.is_finite() {
            self.trip(Abort::SensorNonFinite("accelerometer"), k);
        } else if !m.disp.is_finite() {
            self.trip(Abort::SensorNonFinite("displacement sensor"), k);
        } else {
            if m.accel.abs() >= l.accel_full_scale {
                self.trip(Abort::SensorRange("accelerometer", m.accel), k);
            }
            if m.disp.abs() >= l.disp_full_scale {
                self.trip(Abort::SensorRange("displacement sensor", m.disp), k);
            }
            if m.disp.abs() > l.stroke_m {
                self.trip(Abort::Stroke(m.disp), k);
            }
            if m.accel.abs() > l.accel_m_s2 {
                self.trip(Abort::Acceleration(m.accel), k);
            }
            if m.accel == self.last_accel && reference.abs() > 1e-3 {
                self.stuck += 1;
                if self.stuck >= l.stuck_ticks {
                    self.trip(Abort::SensorStuck("accelerometer", m.accel, self.stuck), k);
                }
            } else {
                self.stuck = 0;
            }
            self.last_accel = m.accel;
            let names = [
                "displacement sensor",
                "pressure A transducer",
                "pressure B transducer",
            ];
            let mut stuck = None;
            for ((w, v), name) in self.still.iter_mut().zip([m.disp, m.pa, m.pb]).zip(names) {
                if let Some(n) = w.push(v, x_ref, l.still_ticks) {
                    stuck = Some((name, v, n));
                }
            }
            if let Some((name, v, n)) = stuck {
                self.trip(Abort::SensorStuck(name, v, n), k);
            }
            if let Some(band) = l.error_band
                && self.phase == Phase::Running
            {
                let n = (0.5 * l.ticks_per_second as f64).max(1.0);
                let w = 1.0 / n;
                let e = m.accel - reference;
                self.err2 += w * (e * e - self.err2);
                self.ref2 += w * (reference * reference - self.ref2);
                if k >= l.ramp_in_ticks + n as usize {
                    let (rms_e, lim) = (
                        self.err2.sqrt(),
                        band * self.ref2.sqrt() + ENVELOPE_FLOOR_M_S2,
                    );
                    if rms_e > lim {
                        self.trip(Abort::TrackingError(rms_e, lim), k);
                    }
                }
            }
        }
        self.saturated = if saturated { self.saturated + 1 } else { 0 };
        if self.saturated >= l.max_saturated_ticks {
            self.trip(Abort::Saturation(self.saturated), k);
        }
        if wake.overrun {
            self.overruns += 1;
            self.consecutive_overruns += 1;
        } else {
            self.consecutive_overruns = 0;
        }
        let too_often = k >= l.ticks_per_second
            && self.overruns as f64 > l.max_overrun_fraction * (k + 1) as f64;
        if l.overruns == OverrunPolicy::Abort
            && (self.consecutive_overruns >= l.max_consecutive_overruns || too_often)
        {
            self.trip(Abort::Overruns(self.consecutive_overruns, self.overruns), k);
        }
        // The ramp-down and the hold last their time on the clock, not a count of
        // ticks: a tick that overran stands for every deadline the timer skipped.
        let periods = if wake.overrun {
            let period_ns = (1e9 / l.ticks_per_second.max(1) as f64).max(1.0);
            1 + (wake.late_ns.max(0) as f64 / period_ns) as usize
        } else {
            1
        };
        self.phase = match self.phase {
            Phase::RampDown(0) => Phase::Hold(l.hold_ticks.saturating_sub(periods - 1)),
            Phase::RampDown(n) => Phase::RampDown(n.saturating_sub(periods)),
            Phase::Hold(0) => Phase::Stopped,
            Phase::Hold(n) => Phase::Hold(n.saturating_sub(periods)),
            p => p,
        };
        self.phase
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> SafetyLimits {
        SafetyLimits::for_rig(&RigParams::default())
    }

    fn obs(velocity: f64, reference: f64, x_ref: f64, saturated: bool) -> Observed {
        Observed {
            velocity,
            reference,
            x_ref,
            saturated,
        }
    }

    fn ok() -> Wake {
        Wake {
            late_ns: 0,
            overrun: false,
        }
    }

    fn meas(a: f64, x: f64) -> Measurement {
        Measurement {
            accel: a,
            disp: x,
            ..Measurement::default()
        }
    }

    #[test]
    fn the_tracking_envelope_trips_on_a_run_gone_wrong_and_only_then() {
        let r = |k: usize| 3.0 * (2.0 * std::f64::consts::PI * 10.0 * k as f64 / 1000.0).sin();
        for band in [None, Some(1.0)] {
            let mut s = Supervisor::new(SafetyLimits {
                error_band: band,
                ..limits()
            });
            // Two seconds of good tracking (10 % error): no trip.
            for k in 0..2000 {
                s.check(
                    k,
                    &meas(1.1 * r(k), 0.0),
                    obs(0.0, r(k), 0.0, false),
                    ok(),
                    false,
                );
            }
            assert!(s.abort().is_none(), "{:?}", s.abort());
            // Then the response grows to three times the reference, inside every
            // absolute limit (3 × 3 m/s² < 2 g × 1.5).
            for k in 2000..3000 {
                s.check(
                    k,
                    &meas(3.0 * r(k), 0.0),
                    obs(0.0, r(k), 0.0, false),
                    ok(),
                    false,
                );
            }
            match band {
                None => assert!(s.abort().is_none()),
                Some(_) => {
                    let (cause, k) = s.abort().expect("the envelope trips");
                    assert_eq!(cause.kind(), "tracking_error", "{cause}");
                    assert!((2000..2600).contains(&k), "tripped at tick {k}");
                }
            }
        }
    }

    #[test]
    fn every_fault_trips_with_its_cause() {
        let cases: Vec<(Measurement, bool, Wake, bool, &str)> = vec![
            (meas(f64::NAN, 0.0), false, ok(), false, "not a number"),
            (
                meas(0.0, 0.2),
                false,
                ok(),
                false,
                "displacement sensor out of range",
            ),
            (meas(0.0, 0.099), false, ok(), false, ""),
            (meas(40.0, 0.0), false, ok(), false, "acceleration limit"),
            (
                meas(49.1, 0.0),
                false,
                ok(),
                false,
                "accelerometer out of range",
            ),
            (meas(0.0, 0.0), false, ok(), true, "operator stop"),
        ];
        for (m, sat, w, stop, want) in cases {
            let mut s = Supervisor::new(limits());
            s.check(10, &m, obs(0.0, 1.0, 0.0, sat), w, stop);
            match s.abort() {
                Some((a, k)) => {
                    assert!(
                        !want.is_empty() && a.to_string().contains(want),
                        "{a} vs {want}"
                    );
                    assert_eq!(k, 10);
                }
                None => assert!(want.is_empty(), "expected {want}"),
            }
        }
        let mut s = Supervisor::new(limits());
        s.check(3, &meas(0.0, 0.0), obs(0.5, 1.0, 0.0, false), ok(), false);
        assert!(matches!(s.abort(), Some((Abort::Velocity(_), 3))));
        // Stroke: beyond the software limit but inside the sensor's range.
        let mut l = limits();
        l.disp_full_scale = 0.2;
        let mut s = Supervisor::new(l);
        s.check(0, &meas(0.0, 0.106), obs(0.0, 1.0, 0.0, false), ok(), false);
        assert!(matches!(s.abort(), Some((Abort::Stroke(_), 0))));
    }

    #[test]
    fn every_sensor_that_repeats_itself_while_the_table_should_move_is_stuck() {
        let l = limits();
        let n = l.still_ticks as usize;
        // A 1 Hz displacement reference of 5 mm; healthy sensors follow it.
        let x = |k: usize| 5e-3 * (2.0 * std::f64::consts::PI * k as f64 / 1000.0).sin();
        let healthy = |k: usize| Measurement {
            accel: 0.1 * x(k) + 1e-3 * (k % 7) as f64,
            disp: x(k),
            pa: 8e6 + 1e8 * x(k),
            pb: 8e6 - 1e8 * x(k),
            ..Measurement::default()
        };
        type Freeze = fn(&mut Measurement);
        let freeze: [(&str, Freeze); 3] = [
            ("displacement sensor", |m| m.disp = 0.0123),
            ("pressure A transducer", |m| m.pa = 7.5e6),
            ("pressure B transducer", |m| m.pb = 7.5e6),
        ];
        for (name, f) in freeze {
            let mut s = Supervisor::new(l);
            for k in 0..(n + 50) {
                let mut m = healthy(k);
                if k >= 20 {
                    f(&mut m);
                }
                s.check(k, &m, obs(0.0, 1.0, x(k), false), ok(), false);
            }
            match s.abort() {
                Some((Abort::SensorStuck(who, _, ticks), at)) => {
                    assert_eq!(who, name);
                    assert_eq!(ticks, l.still_ticks);
                    assert_eq!(at, 20 + n - 1, "{name}");
                }
                other => panic!("{name} frozen: {other:?}"),
            }
            // Frozen while the table is held still (the reference does not move),
            // or healthy: no trip.
            let mut s = Supervisor::new(l);
            for k in 0..(3 * n) {
                let mut m = healthy(k);
                f(&mut m);
                s.check(k, &m, obs(0.0, 1.0, 0.002, false), ok(), false);
            }
            assert_eq!(s.abort(), None, "{name} on a still table");
        }
        let mut s = Supervisor::new(l);
        for k in 0..(3 * n) {
            s.check(k, &healthy(k), obs(0.0, 1.0, x(k), false), ok(), false);
        }
        assert_eq!(s.abort(), None);
        // Channels the rig does not report (NaN pressures) are not watched.
        let mut s = Supervisor::new(l);
        for k in 0..(3 * n) {
            let m = Measurement {
                pa: f64::NAN,
                pb: f64::NAN,
                ..healthy(k)
            };
            s.check(k, &m, obs(0.0, 1.0, x(k), false), ok(), false);
        }
        assert_eq!(s.abort(), None);
    }

    #[test]
    fn stuck_sensor_saturation_and_overruns_need_persistence() {
        let l = limits();
        let mut s = Supervisor::new(l);
        for k in 0..(l.stuck_ticks as usize + 2) {
            s.check(k, &meas(0.25, 0.0), obs(0.0, 1.0, 0.0, false), ok(), false);
        }
        assert!(matches!(s.abort(), Some((Abort::SensorStuck(..), _))));
        let mut s = Supervisor::new(l);
        for k in 0..(l.max_saturated_ticks as usize) {
            s.check(
                k,
                &meas(k as f64 * 1e-3, 0.0),
                obs(0.0, 1.0, 0.0, true),
                ok(),
                false,
            );
        }
        assert!(matches!(s.abort(), Some((Abort::Saturation(_), _))));
        let mut s = Supervisor::new(l);
        let late = Wake {
            late_ns: 2_000_000,
            overrun: true,
        };
        for k in 0..(l.max_consecutive_overruns as usize) {
            s.check(
                k,
                &meas(k as f64 * 1e-3, 0.0),
                obs(0.0, 1.0, 0.0, false),
                late,
                false,
            );
        }
        assert!(matches!(s.abort(), Some((Abort::Overruns(..), _))));
        // Recorded, not acted on: a whole run of overruns goes through.
        let mut s = Supervisor::new(SafetyLimits {
            overruns: OverrunPolicy::Record,
            ..l
        });
        for k in 0..(4 * l.ticks_per_second) {
            s.check(
                k,
                &meas(k as f64 * 1e-3, 0.0),
                obs(0.0, 1.0, 0.0, false),
                late,
                false,
            );
        }
        assert_eq!(s.abort(), None);
    }

    #[test]
    fn abort_ramps_down_holds_then_stops() {
        let l = limits();
        let mut s = Supervisor::new(l);
        let k0 = 2 * l.ramp_in_ticks;
        assert_eq!(s.reference_scale(0), 0.0);
        assert_eq!(s.reference_scale(k0), 1.0);
        s.trip(Abort::Operator, k0);
        let mut scales = Vec::new();
        let mut k = k0;
        while s.phase() != Phase::Stopped {
            scales.push(s.reference_scale(k));
            s.check(
                k,
                &meas(k as f64 * 1e-3, 0.0),
                obs(0.0, 0.0, 0.0, false),
                ok(),
                false,
            );
            k += 1;
        }
        assert_eq!(scales[0], 1.0);
        assert!(scales.windows(2).all(|w| w[1] <= w[0]));
        assert_eq!(*scales.last().unwrap(), 0.0);
        assert!(scales.len() >= l.ramp_out_ticks + l.hold_ticks);
        // An abort on the last tick of a run fits in the run's largest tick count.
        assert!(
            k0 + scales.len() <= l.max_run_ticks(k0 + 1),
            "{} ticks after the abort",
            scales.len()
        );
        // Ticks that overrun (each 2.5 periods late, as under a stalled machine) skip
        // deadlines; the ramp-down and hold still take their time on the clock.
        let late = Wake {
            late_ns: 2_500_000,
            overrun: true,
        };
        let mut s = Supervisor::new(SafetyLimits {
            overruns: OverrunPolicy::Record,
            ..l
        });
        s.trip(Abort::Operator, k0);
        let (mut k, mut clock) = (k0, 0usize);
        let mut ramp_clock = 0;
        while s.phase() != Phase::Stopped {
            s.check(
                k,
                &meas(k as f64 * 1e-3, 0.0),
                obs(0.0, 0.0, 0.0, false),
                late,
                false,
            );
            k += 1;
            clock += 3; // this tick and the two deadlines it skipped
            if matches!(s.phase(), Phase::RampDown(_)) {
                ramp_clock = clock;
            }
        }
        let (ramp, total) = (l.ramp_out_ticks, l.ramp_out_ticks + l.hold_ticks);
        assert!(
            ramp_clock.abs_diff(ramp) <= 3 && clock.abs_diff(total) <= 6,
            "ramp-down over {ramp_clock} periods (expected {ramp}), stopped after {clock} ({total})"
        );
        // I/O faults stop at once.
        let mut s = Supervisor::new(l);
        s.trip(
            Abort::Io(IoFault::Timeout {
                consecutive: 4,
                allowed: 3,
            }),
            5,
        );
        assert_eq!(s.phase(), Phase::Stopped);
    }
}
