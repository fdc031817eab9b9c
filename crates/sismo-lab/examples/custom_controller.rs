//! A controller of one's own, played through the library's table: the design's TVC
//! law fed `a_ref + τ·da_ref/dt`, the lead computed online each tick (a causal
//! stand-in for the inverses Sismo ships), against the TVC alone, on the twin.
//!
//! ```sh
//! cargo run --release -p sismo-lab --example custom_controller -- [TAU_MS]
//! ```
//!
//! Anything that implements [`Controller`] runs on every table: the twin offline,
//! the twin in real time, a rig over UDP. Its `step` must not allocate or panic.

use sismo_core::control::Tvc;
use sismo_core::plant::Measurement;
use sismo_lab::LabError;
use sismo_lab::reference::{ReferenceSpec, Shape, build};
use sismo_lab::rig_file::load_rig;
use sismo_lab::session::design_on_twin;
use sismo_lab::settings::DesignSettings;
use sismo_lab::summary::summarise;
use sismo_lab::table::{Table, TwinTable};
use sismo_rt::controller::{Controller, Tick};

/// The TVC law fed the reference with a first-order lead: `r + τ·ṙ`, the
/// derivative a backward difference. No preview, so no pre-actuation.
struct LeadTvc<'a> {
    tvc: Tvc,
    reference: &'a [f64],
    /// τ·fs: the lead in samples.
    lead_samples: f64,
    /// The previous reference sample (scaled).
    previous: f64,
    /// The supervisor's reference scale (soft start, controlled abort).
    scale: f64,
}

impl Controller for LeadTvc<'_> {
    fn lead(&self) -> usize {
        0
    }
    fn ticks(&self) -> usize {
        self.reference.len()
    }
    fn step(&mut self, k: usize, m: &Measurement) -> Tick {
        let r = self.scale * self.reference.get(k).copied().unwrap_or(0.0);
        let shaped = r + self.lead_samples * (r - self.previous);
        self.previous = r;
        let o = self.tvc.step(shaped, m.disp, m.accel);
        Tick {
            command: o.command,
            reference: self.reference.get(k).copied().unwrap_or(0.0),
            shaped,
            x_ref: o.x_ref,
            a_gen: o.a_gen,
            v_hat: o.v_hat,
            saturated: o.saturated,
        }
    }
    fn set_reference_scale(&mut self, scale: f64) {
        self.scale = scale;
    }
}

fn main() -> Result<(), LabError> {
    let tau_ms: f64 = match std::env::args().nth(1) {
        Some(s) => s
            .parse()
            .ok()
            .filter(|t: &f64| t.is_finite() && *t >= 0.0 && *t <= 50.0)
            .ok_or_else(|| {
                LabError::Settings(format!("TAU_MS is a lead in ms, 0 to 50; got '{s}'"))
            })?,
        None => 3.0,
    };
    let params = load_rig(None)?;
    let fs = params.simulation.sample_rate_hz;
    let design = design_on_twin(
        &params,
        "embedded default",
        &DesignSettings::default(),
        &mut |_| {},
    )?
    .design;
    let spec = ReferenceSpec {
        duration_s: 10.0,
        ..ReferenceSpec::new(Shape::Random {
            band_hz: (2.0, 20.0),
            seed: 1,
        })
    };
    let reference = build(&spec, fs)?;
    let mut table = TwinTable {
        params: params.clone(),
        description: "embedded default".into(),
    };
    for (name, tau) in [("tvc alone", 0.0), ("tvc + lead", tau_ms * 1e-3)] {
        let mut ctrl = LeadTvc {
            tvc: Tvc::new(design.tvc_config())
                .map_err(|e| LabError::Design(format!("tvc: {e}")))?,
            reference: &reference.values,
            lead_samples: tau * fs,
            previous: 0.0,
            scale: 1.0,
        };
        let rec = table.play(&mut ctrl, 7, name)?;
        let s = summarise(&rec, fs, &params.limits);
        let pct = |v: Option<f64>| v.map_or("–".into(), |x| format!("{:.2} %", 100.0 * x));
        println!(
            "{name:<11} RMS index (eq. 27) {} measured, {} true; peak table acceleration {:.3} g",
            pct(s.rms_index),
            pct(s.rms_index_true_accel),
            s.peak_table_accel_g.unwrap_or(f64::NAN)
        );
    }
    Ok(())
}
