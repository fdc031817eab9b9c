//! The controllers a design offers, by name, built for a reference.
//!
//! | name | what shapes the TVC's reference |
//! |---|---|
//! | `tvc` | three-variable control on the reference |
//! | `ffinv` | ZMETC inverse (paper eq. 13–14) → TVC |
//! | `ffinv-zpetc` | ZPETC inverse → TVC |
//! | `ffinv-npzi` | NPZ-ignore inverse → TVC |
//! | `ffinv-preview` | exact inverse with 20 samples of preview → TVC |
//! | `proposed` | ZMETC feedforward + disturbance observer → TVC |
//! | `proposed-zpetc` | ZPETC feedforward + disturbance observer → TVC |
//! | `precision` | the feedforward that measured best at design time (friction compensated or not) → generator inverse → TVC |
//!
//! A feedforward depends on the reference alone, so it is computed for the whole
//! run when the controller is built (`sismo_rt::controller::Drive`); a tick reads
//! it, then runs the observer (the `proposed` rows) and the TVC law.
//!
//! Every feedforward beyond the paper's (`ffinv-zpetc`, `ffinv-npzi`,
//! `ffinv-preview`, `precision`) is followed by the regularised inverse of the TVC's
//! reference generator (`sismo_core::control::GeneratorInverse`, corner in the
//! design), so the TVC tracks what the feedforward asks for and not its high-pass.
//! The paper's rows (`ffinv`, `proposed`) and the observer controllers keep the
//! published structure, generator in the loop: the observer's nominal plant is the
//! model times that generator.
//!
//! A friction-compensated `precision` inverts the model with friction conditioned
//! out (`design.friction.model`) and is fed the reference minus the friction path's
//! prediction `H_F·F̂(v_ref)`, computed once for the whole reference when the
//! controller is built (`sismo_core::friction`); the run is still judged against the
//! reference itself. With `design.sensing.track` = `platform` (the default), what
//! `precision` feeds its feedforward first goes through the known sensing path
//! (`sismo_core::sensing`), so that the platform, not the sensor, follows the
//! reference.

use crate::LabError;
use crate::design::{Design, PrecisionChoice, Track};
use sismo_core::control::{
    DisturbanceObserver, DobDesign, GeneratorInverse, GeneratorInverseSpec, Gsig, InlineObserver,
    Tvc,
};
use sismo_core::inverse::CausalInverse;
use sismo_rt::controller::{Controller, Direct, Drive, Observer, OuterLoop, TvcController};
use std::borrow::Cow;

/// A controller of a design.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ControllerKind {
    /// TVC alone.
    Tvc,
    /// Feedforward inverse (ZMETC) + TVC.
    Ffinv,
    /// ZPETC feedforward + TVC.
    FfinvZpetc,
    /// NPZ-ignore feedforward + TVC.
    FfinvNpzi,
    /// Exact inverse with preview + TVC.
    FfinvPreview,
    /// The paper's proposed scheme: ZMETC feedforward + DOB + TVC.
    Proposed,
    /// ZPETC feedforward + DOB + TVC.
    ProposedZpetc,
    /// The design's best feedforward, generator inverted.
    Precision,
}

impl ControllerKind {
    /// Every controller, in the order reports list them.
    pub const ALL: [ControllerKind; 8] = [
        ControllerKind::Tvc,
        ControllerKind::Ffinv,
        ControllerKind::Proposed,
        ControllerKind::FfinvZpetc,
        ControllerKind::ProposedZpetc,
        ControllerKind::FfinvPreview,
        ControllerKind::FfinvNpzi,
        ControllerKind::Precision,
    ];

    /// The feedforward controllers `precision` chooses among.
    pub const PRECISION_CANDIDATES: [ControllerKind; 3] = [
        ControllerKind::FfinvZpetc,
        ControllerKind::FfinvPreview,
        ControllerKind::FfinvNpzi,
    ];

    /// The name the CLI and reports use.
    pub fn name(&self) -> &'static str {
        match self {
            ControllerKind::Tvc => "tvc",
            ControllerKind::Ffinv => "ffinv",
            ControllerKind::FfinvZpetc => "ffinv-zpetc",
            ControllerKind::FfinvNpzi => "ffinv-npzi",
            ControllerKind::FfinvPreview => "ffinv-preview",
            ControllerKind::Proposed => "proposed",
            ControllerKind::ProposedZpetc => "proposed-zpetc",
            ControllerKind::Precision => "precision",
        }
    }

    /// Parses a name.
    pub fn parse(s: &str) -> Result<Self, LabError> {
        ControllerKind::ALL
            .iter()
            .copied()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                LabError::Settings(format!(
                    "controller '{s}' is unknown; use one of {}",
                    ControllerKind::ALL
                        .iter()
                        .map(|k| k.name())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })
    }

    /// The inverse it uses, if any (`precision`'s is the design's choice: see
    /// [`ControllerKind::inverse_in`]).
    pub fn inverse(&self) -> Option<&'static str> {
        match self {
            ControllerKind::Tvc | ControllerKind::Precision => None,
            ControllerKind::Ffinv | ControllerKind::Proposed => Some("zmetc"),
            ControllerKind::FfinvZpetc | ControllerKind::ProposedZpetc => Some("zpetc"),
            ControllerKind::FfinvNpzi => Some("npzi"),
            ControllerKind::FfinvPreview => Some("preview"),
        }
    }

    /// The inverse it uses in `design`: [`ControllerKind::inverse`], or for
    /// `precision` the one the design chose (none if it has not chosen).
    pub fn inverse_in(&self, design: &Design) -> Option<String> {
        match self {
            ControllerKind::Precision => design.precision.as_ref().map(|p| p.inverse.clone()),
            k => k.inverse().map(str::to_string),
        }
    }

    /// True if it inverts the TVC's reference generator after its feedforward.
    pub fn inverts_generator(&self) -> bool {
        matches!(
            self,
            ControllerKind::FfinvZpetc
                | ControllerKind::FfinvNpzi
                | ControllerKind::FfinvPreview
                | ControllerKind::Precision
        )
    }

    /// True if it has the disturbance observer.
    pub fn has_observer(&self) -> bool {
        matches!(
            self,
            ControllerKind::Proposed | ControllerKind::ProposedZpetc
        )
    }
}

impl std::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Builds `kind` from `design` for `reference` (m/s² per tick at the design's rate).
/// Refuses a controller the design cannot offer (no robustly stable observer, say),
/// naming why.
pub fn build<'a>(
    design: &Design,
    kind: ControllerKind,
    reference: &'a [f64],
) -> Result<Box<dyn Controller + 'a>, LabError> {
    build_driven(design, kind, reference, None)
}

/// [`build`], with the controller fed `drive` instead of what it would compute from
/// the reference (an iterated drive, `sismo iterate`); the run is still judged
/// against `reference`. `drive` must have the reference's length.
pub fn build_driven<'a>(
    design: &Design,
    kind: ControllerKind,
    reference: &'a [f64],
    drive: Option<Vec<f64>>,
) -> Result<Box<dyn Controller + 'a>, LabError> {
    if kind == ControllerKind::Precision {
        let Some(choice) = &design.precision else {
            return Err(LabError::Refused(
                "the design has not chosen a feedforward for 'precision' (its validation runs \
                 failed; see its notes); redo the design or use ffinv-zpetc"
                    .into(),
            ));
        };
        return build_precision_driven(design, choice, reference, drive);
    }
    let tvc = Tvc::new(design.tvc_config()).map_err(|e| LabError::Design(format!("tvc: {e}")))?;
    let fed = fed_sequence(reference, drive)?;
    let Some(inv_name) = kind.inverse_in(design) else {
        return boxed(tvc, Drive::direct(fed), Direct, reference);
    };
    let inv_name = inv_name.as_str();
    let inv = design.inverse(inv_name)?;
    let preview = inv.preview;
    let inverse =
        CausalInverse::new(&inv).map_err(|e| LabError::Design(format!("{inv_name}: {e}")))?;
    if kind.has_observer() {
        let Some(design_dob) = design.observer(inv_name)? else {
            return Err(LabError::Refused(format!(
                "the design has no robustly stable observer around its {inv_name} inverse, so \
                 '{kind}' is not available (see the design's notes); use the feedforward alone"
            )));
        };
        let drive = Drive::through(inverse, preview, &fed);
        return observer_controller(tvc, drive, &design_dob, reference);
    }
    let inverse = if kind.inverts_generator() {
        then_generator_inverse(design, inverse)?
    } else {
        inverse
    };
    boxed(
        tvc,
        Drive::through(inverse, preview, &fed),
        Direct,
        reference,
    )
}

/// The TVC behind `drive` and the observer of `dob`: inline for the shapes designs
/// give (`sismo_core::for_each_inline_shape`, without a FIR part, a delay of up to
/// `MAX_INLINE_DELAY`), the general observer otherwise; the same arithmetic either
/// way.
fn observer_controller<'a>(
    tvc: Tvc,
    drive: Drive<'a>,
    dob: &DobDesign,
    reference: &'a [f64],
) -> Result<Box<dyn Controller + 'a>, LabError> {
    let err = |e: sismo_core::Error| LabError::Design(format!("observer: {e}"));
    macro_rules! inline_shapes {
        ($(($nf:literal, $nq:literal)),*) => {
            $(
                if let Some(k) = InlineObserver::<$nf, $nq>::new(dob).map_err(err)? {
                    return boxed(tvc, drive, Observer { dob: k }, reference);
                }
            )*
        };
    }
    sismo_core::for_each_inline_shape!(inline_shapes);
    let general = DisturbanceObserver::new(dob).map_err(err)?;
    boxed(tvc, drive, Observer { dob: general }, reference)
}

/// What the controller's feedforward is fed: `drive` when there is one (it must
/// have the reference's length), else the reference itself.
fn fed_sequence<'a>(
    reference: &'a [f64],
    drive: Option<Vec<f64>>,
) -> Result<Cow<'a, [f64]>, LabError> {
    match drive {
        None => Ok(Cow::Borrowed(reference)),
        Some(d) if d.len() == reference.len() => Ok(Cow::Owned(d)),
        Some(d) => Err(LabError::Settings(format!(
            "the corrected reference has {} samples, the reference {}",
            d.len(),
            reference.len()
        ))),
    }
}

/// `inverse` followed by the regularised inverse of the TVC's generator, run as
/// one cascade (`CausalInverse::followed_by`: the two in series, to the bit). The
/// TVC then tracks what the feedforward asks for, high-passed only below the
/// generator inverse's corner.
fn then_generator_inverse(
    design: &Design,
    inverse: CausalInverse,
) -> Result<CausalInverse, LabError> {
    let g = GeneratorInverse::new(design.tvc.gsig, design.generator_inverse, design.fs)
        .map_err(|e| LabError::Design(format!("generator inverse: {e}")))?;
    inverse
        .followed_by(&g)
        .map_err(|e| LabError::Design(format!("generator inverse: {e}")))
}

/// The controller of a drive and an outer loop.
fn boxed<'a, O: OuterLoop + 'a>(
    tvc: Tvc,
    drive: Drive<'a>,
    outer: O,
    reference: &'a [f64],
) -> Result<Box<dyn Controller + 'a>, LabError> {
    Ok(Box::new(
        TvcController::with(tvc, drive, outer, reference).map_err(LabError::Settings)?,
    ))
}

/// Builds `precision` as `choice` says (the design's own choice, or a candidate
/// being validated): its inverse, then the generator inverse, then the TVC; with
/// friction compensation, the inverse of the friction-conditioned model fed the
/// reference minus the friction path's prediction.
pub fn build_precision<'a>(
    design: &Design,
    choice: &PrecisionChoice,
    reference: &'a [f64],
) -> Result<Box<dyn Controller + 'a>, LabError> {
    build_precision_driven(design, choice, reference, None)
}

/// What `precision` feeds its feedforward for `reference`: the reference through
/// the sensing path when it tracks the platform, less the friction correction when
/// it compensates friction (module docs). The first drive of an iteration.
pub fn precision_drive(
    design: &Design,
    choice: &PrecisionChoice,
    reference: &[f64],
) -> Result<Vec<f64>, LabError> {
    let mut fed = design.sensing.target(reference, design.fs);
    if choice.friction {
        let f = design.friction.as_ref().ok_or_else(|| {
            LabError::Design(
                "precision compensates friction but the design has no friction identification"
                    .into(),
            )
        })?;
        let c = f
            .path(design.fs)?
            .correction(
                reference,
                &f.fit.model,
                design.generator_inverse.effective(),
                (f.path_band_hz[0], f.path_band_hz[1]),
            )
            .map_err(|e| LabError::Design(format!("friction correction: {e}")))?;
        let d = choice.friction_delay_samples;
        let n = c.len() as i64;
        for (k, x) in fed.iter_mut().enumerate() {
            let j = k as i64 - d as i64;
            if (0..n).contains(&j) {
                *x -= c[j as usize];
            }
        }
    }
    Ok(fed)
}

fn build_precision_driven<'a>(
    design: &Design,
    choice: &PrecisionChoice,
    reference: &'a [f64],
    drive: Option<Vec<f64>>,
) -> Result<Box<dyn Controller + 'a>, LabError> {
    let tvc = Tvc::new(design.tvc_config()).map_err(|e| LabError::Design(format!("tvc: {e}")))?;
    let name = choice.inverse.as_str();
    let inv = if choice.friction {
        design
            .friction
            .as_ref()
            .ok_or_else(|| {
                LabError::Design(
                    "precision compensates friction but the design has no friction identification"
                        .into(),
                )
            })?
            .inverse(name, design.fs)?
    } else {
        design.inverse(name)?
    };
    let preview = inv.preview;
    let inverse = CausalInverse::new(&inv).map_err(|e| LabError::Design(format!("{name}: {e}")))?;
    let inverse = then_generator_inverse(design, inverse)?;
    let fed = match drive {
        Some(d) => d,
        None => precision_drive(design, choice, reference)?,
    };
    let fed = fed_sequence(reference, Some(fed))?;
    boxed(
        tvc,
        Drive::through(inverse, preview, &fed),
        Direct,
        reference,
    )
}

/// The drive `kind` starts from on `reference`: precision's own fed sequence, or
/// the reference itself for every other controller.
pub fn initial_drive(
    design: &Design,
    kind: ControllerKind,
    reference: &[f64],
) -> Result<Vec<f64>, LabError> {
    match (kind, &design.precision) {
        (ControllerKind::Precision, Some(choice)) => precision_drive(design, choice, reference),
        _ => Ok(reference.to_vec()),
    }
}

/// What `kind` makes follow the reference on `design`, and for `precision`
/// tracking the platform the sensing floor of `reference`: the measured index a
/// platform that followed the reference exactly would score, the sensing path
/// (anti-alias lag, the joint's shape) being all that is left between them. As
/// JSON for summaries: `{"track", "floor"}`.
pub fn sensing_summary(
    design: &Design,
    kind: ControllerKind,
    reference: &[f64],
) -> serde_json::Value {
    let precision = kind == ControllerKind::Precision;
    let track = if precision {
        design.sensing.track
    } else {
        Track::Sensor
    };
    let (floor, floor_true) = if track == Track::Sensor {
        (None, None)
    } else {
        design.sensing.floors(reference, design.fs)
    };
    serde_json::json!({
        "track": track.name(),
        "share": if precision { Some(design.sensing.share()) } else { None },
        "path": design.sensing.path,
        "floor": floor,
        "floor_true": floor_true,
    })
}

/// The generator whose output `kind` makes the TVC track, for the limits preview:
/// the design's own, or the effective one after the generator inverse (which
/// restores the reference's long-period motion down to the inverse's corner).
pub fn commanded_generator(gsig: Gsig, spec: GeneratorInverseSpec, kind: ControllerKind) -> Gsig {
    if kind.inverts_generator() {
        spec.effective()
    } else {
        gsig
    }
}

/// The controllers `design` can build.
pub fn available(design: &Design) -> Vec<ControllerKind> {
    ControllerKind::ALL
        .iter()
        .copied()
        .filter(|k| match k.inverse_in(design) {
            _ if *k == ControllerKind::Precision => design.precision.is_some(),
            None => *k == ControllerKind::Tvc,
            Some(i) => {
                design.inverses.iter().any(|x| x.name == i)
                    && (!k.has_observer() || matches!(design.observer(&i), Ok(Some(_))))
            }
        })
        .collect()
}
