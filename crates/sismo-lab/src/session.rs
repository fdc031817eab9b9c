//! A test's preparation, before anything moves: the design (loaded, or made on
//! the rig's twin), the rig, the reference checked against the rig's limits, and
//! the check that the design was made for the rig's sample rate.
//!
//! It comes in two steps so that a front end can refuse everything cheap before it
//! creates an output folder: [`plan`] loads and checks (no design is made);
//! [`Plan::design`] then makes the design when none was given and checks its rate.
//!
//! ```no_run
//! use sismo_lab::controllers::ControllerKind;
//! use sismo_lab::reference::{Record, ReferenceSpec, Shape};
//! use sismo_lab::session::{DesignSource, RigCheck, RigChoice, RunRequest, plan};
//! let spec = ReferenceSpec { time_scale: 0.5, ..ReferenceSpec::new(Shape::Record(Record::ElCentro)) };
//! let request = RunRequest {
//!     controller: Some(ControllerKind::Precision),
//!     design: DesignSource::File("design.json".into()),
//!     rig: RigChoice::DesignsOwn,
//!     reference: spec,
//!     rig_check: RigCheck::Refuse,
//! };
//! let prepared = plan(&request).unwrap().design(&mut |_| {}).unwrap();
//! println!("{} on {}", prepared.reference.description, prepared.rig_desc);
//! ```

use crate::LabError;
use crate::controllers::{ControllerKind, commanded_generator};
use crate::design::Design;
use crate::procedure::{DesignOutcome, design};
use crate::reference::{Reference, ReferenceSpec, build, check_against};
use crate::rig_file::load_rig;
use crate::settings::DesignSettings;
use crate::table::TwinTable;
use sismo_core::control::LimitsPreview;
use sismo_core::plant::RigParams;
use std::path::{Path, PathBuf};

/// Where the design comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum DesignSource {
    /// A design file.
    File(PathBuf),
    /// Made on the rig's twin with these settings.
    Make(DesignSettings),
}

/// Which rig the test plays on.
#[derive(Debug, Clone, PartialEq)]
pub enum RigChoice {
    /// A rig file.
    File(PathBuf),
    /// The design's own twin (its rig file is inside it), else the embedded default.
    DesignsOwn,
}

/// What a test asks for.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRequest {
    /// The controller [default: `precision`, or where the design does not offer
    /// it the best it does: `proposed`, `ffinv`, then `tvc`].
    pub controller: Option<ControllerKind>,
    /// The design.
    pub design: DesignSource,
    /// The rig.
    pub rig: RigChoice,
    /// The reference.
    pub reference: ReferenceSpec,
    /// What to do with a design made on another table than the rig's twin.
    pub rig_check: RigCheck,
}

/// What a design made on another table than the one it is played on gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RigCheck {
    /// Refused ([`LabError::OtherRig`]) when the tables differ by more than
    /// [`RIG_TOLERANCE`].
    Refuse,
    /// Played, with a warning naming each difference.
    Warn,
}

/// How far a rig may differ from the design's table in moving mass, valve
/// natural frequency and oil-column frequency, as a fraction (10 %).
pub const RIG_TOLERANCE: f64 = 0.10;

pub use crate::error::RigDifference;

/// The quantities that set a table's dynamics, as the comparison of two tables
/// reads them: the moving mass (platform, payload, rod and specimen, kg), the
/// valve's natural frequency (Hz) and the oil column's (Merritt's ωh at
/// mid-stroke, Hz; none if the rig file's hydraulics give none).
pub fn table_figures(p: &RigParams) -> [(&'static str, Option<f64>, &'static str); 3] {
    let oil = sismo_core::plant::merritt(p, 0.0)
        .ok()
        .map(|m| m.omega_h / (2.0 * std::f64::consts::PI))
        .filter(|f| f.is_finite() && *f > 0.0);
    [
        (
            "moving mass",
            Some(p.moving_mass() + p.specimen.mass_kg),
            "kg",
        ),
        (
            "valve natural frequency",
            Some(p.valve.natural_freq_hz),
            "Hz",
        ),
        ("oil-column frequency", oil, "Hz"),
    ]
}

/// Where `rig` differs from `design_rig` by more than [`RIG_TOLERANCE`].
pub fn rig_differences(design_rig: &RigParams, rig: &RigParams) -> Vec<RigDifference> {
    table_figures(design_rig)
        .into_iter()
        .zip(table_figures(rig))
        .filter_map(|((what, d, unit), (_, r, _))| {
            let (d, r) = (d?, r?);
            ((r - d).abs() > RIG_TOLERANCE * d.abs()).then_some(RigDifference {
                what,
                design: d,
                rig: r,
                unit,
            })
        })
        .collect()
}

/// Checks that `design` was made on a table like `rig` (see [`rig_differences`]):
/// `Ok` with the warnings to show when it was not and `check` lets it play, else
/// the refusal. A design that does not know its table's parameters (made on a
/// rig over UDP before designs recorded them) gets a warning saying so.
pub fn check_rig(
    design: &Design,
    rig: &RigParams,
    rig_desc: &str,
    check: RigCheck,
) -> Result<Vec<String>, LabError> {
    let Some(made_on) = &design.rig.params else {
        return Ok(vec![format!(
            "the design was made on {} ({}) and does not record that table's parameters: it cannot be checked against {rig_desc}",
            design.rig.description, design.rig.io
        )]);
    };
    let differences = rig_differences(made_on, rig);
    if differences.is_empty() {
        return Ok(Vec::new());
    }
    match check {
        RigCheck::Refuse => Err(LabError::OtherRig {
            design_table: format!("{} ({})", design.rig.description, design.rig.io),
            rig: rig_desc.to_string(),
            differences,
        }),
        RigCheck::Warn => Ok(vec![format!(
            "the design was made on another table ({} ({})) than {rig_desc}, played anyway: {}",
            design.rig.description,
            design.rig.io,
            differences
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join("; ")
        )]),
    }
}

/// A request checked: everything but the design, which may still have to be made.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The controller (when none was asked, `precision`, changed once the
    /// design is known if it does not offer it).
    pub kind: ControllerKind,
    /// The controller was asked for (not the default).
    pub kind_asked: bool,
    /// The rig (the twin's parameters, and the limits the supervisor enforces).
    pub params: RigParams,
    /// Where the rig came from.
    pub rig_desc: String,
    /// The reference at the rig's rate.
    pub reference: Reference,
    /// What it asks of the table.
    pub preview: LimitsPreview,
    /// The design, when it was loaded.
    pub loaded: Option<(Design, PathBuf)>,
    /// The settings to make it with otherwise.
    pub settings: DesignSettings,
    /// What a lab must know that was let through (a design of another table).
    pub warnings: Vec<String>,
}

/// A test ready to play.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The controller.
    pub kind: ControllerKind,
    /// The rig.
    pub params: RigParams,
    /// Where the rig came from.
    pub rig_desc: String,
    /// The reference at the rig's rate.
    pub reference: Reference,
    /// What it asks of the table.
    pub preview: LimitsPreview,
    /// The design.
    pub design: Design,
    /// Where the design came from (its file), or `None` when it was just made.
    pub design_file: Option<PathBuf>,
    /// What a lab must know that was let through (a design of another table).
    pub warnings: Vec<String>,
}

/// The rig to run on: a rig file, else the design's own twin, else the embedded
/// default; with where it came from.
pub fn rig_for(rig: &RigChoice, design: Option<&Design>) -> Result<(RigParams, String), LabError> {
    match (rig, design.and_then(|d| d.rig.params.clone())) {
        (RigChoice::File(p), _) => Ok((load_rig(Some(p))?, p.display().to_string())),
        (RigChoice::DesignsOwn, Some(params)) => {
            let d = design
                .map(|d| d.rig.description.clone())
                .unwrap_or_default();
            Ok((params, format!("{d} (the design's twin)")))
        }
        (RigChoice::DesignsOwn, None) => Ok((load_rig(None)?, "embedded default".into())),
    }
}

/// Loads a design file.
pub fn load_design(path: &Path) -> Result<Design, LabError> {
    Design::load(path)
}

/// Checks a request: loads the design file if one is named, picks the rig, builds
/// the reference at its rate and checks it against its limits through the
/// generator the controller commands. Nothing is designed yet.
pub fn plan(request: &RunRequest) -> Result<Plan, LabError> {
    let (loaded, settings) = match &request.design {
        DesignSource::File(p) => (
            Some((load_design(p)?, p.clone())),
            DesignSettings::default(),
        ),
        DesignSource::Make(s) => (None, s.clone()),
    };
    let design = loaded.as_ref().map(|(d, _)| d);
    let (params, rig_desc) = rig_for(&request.rig, design)?;
    let warnings = match design {
        Some(d) => check_rig(d, &params, &rig_desc, request.rig_check)?,
        None => Vec::new(),
    };
    let gsig = design.map_or(settings.gsig, |d| d.tvc.gsig);
    let gi = design.map_or(settings.generator_inverse, |d| d.generator_inverse);
    let fs = params.simulation.sample_rate_hz;
    let reference = build(&request.reference, fs)?;
    let kind = request.controller.unwrap_or(ControllerKind::Precision);
    let preview = check_against(
        &params.limits,
        fs,
        &reference,
        &[commanded_generator(gsig, gi, kind)],
    )?;
    Ok(Plan {
        kind,
        kind_asked: request.controller.is_some(),
        params,
        rig_desc,
        reference,
        preview,
        loaded,
        settings,
        warnings,
    })
}

/// Refuses a design made for another sample rate than the rig's.
pub fn check_rate(design: &Design, params: &RigParams) -> Result<(), LabError> {
    let fs = params.simulation.sample_rate_hz;
    if (design.fs - fs).abs() > 1e-9 * fs {
        return Err(LabError::Refused(format!(
            "the design is for {} Hz but the rig runs at {fs} Hz; make a design for this rig",
            design.fs
        )));
    }
    Ok(())
}

/// Designs on the twin of `params`.
pub fn design_on_twin(
    params: &RigParams,
    description: &str,
    s: &DesignSettings,
    progress: &mut dyn FnMut(&str),
) -> Result<DesignOutcome, LabError> {
    let mut table = TwinTable {
        params: params.clone(),
        description: description.to_string(),
    };
    design(&mut table, s, progress)
}

impl Plan {
    /// The design: the loaded one, or one made now on the rig's twin (`progress`
    /// hears each step); checked against the rig's rate.
    pub fn design(self, progress: &mut dyn FnMut(&str)) -> Result<Prepared, LabError> {
        let (design, design_file) = match self.loaded {
            Some((d, p)) => (d, Some(p)),
            None => (
                design_on_twin(&self.params, &self.rig_desc, &self.settings, progress)?.design,
                None,
            ),
        };
        check_rate(&design, &self.params)?;
        let mut warnings = self.warnings;
        let mut kind = self.kind;
        let mut preview = self.preview;
        let offered = crate::controllers::available(&design);
        if !self.kind_asked && !offered.contains(&kind) {
            let fallback = [
                ControllerKind::Proposed,
                ControllerKind::Ffinv,
                ControllerKind::Tvc,
            ]
            .into_iter()
            .find(|k| offered.contains(k))
            .unwrap_or(ControllerKind::Tvc);
            warnings.push(format!(
                "the design does not offer {kind} (see its notes): {fallback} plays instead"
            ));
            kind = fallback;
            preview = check_against(
                &self.params.limits,
                self.params.simulation.sample_rate_hz,
                &self.reference,
                &[commanded_generator(
                    design.tvc.gsig,
                    design.generator_inverse,
                    kind,
                )],
            )?;
        }
        Ok(Prepared {
            kind,
            params: self.params,
            rig_desc: self.rig_desc,
            reference: self.reference,
            preview,
            design,
            design_file,
            warnings,
        })
    }
}

/// Reads a drive file (`sismo iterate`'s drive.csv): the reference and the drive,
/// m/s² per tick at `fs`; the time column must step at 1/fs.
pub fn load_drive(path: &Path, fs: f64) -> Result<(Vec<f64>, Vec<f64>), LabError> {
    let c = crate::columns::read_columns(path, &["time_s", "reference_m_s2", "drive_m_s2"])?;
    let (t, r, d) = (&c.data[0], &c.data[1], &c.data[2]);
    if r.len() < 2 {
        return Err(LabError::Input(format!(
            "{}: a drive needs at least two rows",
            path.display()
        )));
    }
    let dt = t[1] - t[0];
    if (dt * fs - 1.0).abs() > 1e-6 {
        return Err(LabError::Input(format!(
            "{}: the drive steps at {dt} s but the rig runs at {fs} Hz; iterate again for this rig",
            path.display()
        )));
    }
    Ok((r.clone(), d.clone()))
}

/// A drive file replayed instead of the reference it was iterated for: the file's
/// reference replaces `reference`, and its drive is checked against the rig's
/// limits; returns the drive.
pub fn replay_drive(
    path: &Path,
    design: &Design,
    kind: ControllerKind,
    params: &RigParams,
    reference: &mut Reference,
) -> Result<Vec<f64>, LabError> {
    let (r, d) = load_drive(path, design.fs)?;
    crate::iterate::check_drive(design, kind, &d, &params.limits)
        .map_err(|e| LabError::Refused(format!("{}: {e}", path.display())))?;
    reference.values = r;
    reference.description = format!("the reference of the drive {}", path.display());
    Ok(d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_that_differ_by_more_than_a_tenth_are_named_with_both_values() {
        let base = RigParams::default();
        assert!(rig_differences(&base, &base).is_empty());
        // 5 % more payload mass: within the tolerance.
        let mut near = base.clone();
        near.mass.payload_kg += 0.05 * base.moving_mass();
        assert!(rig_differences(&base, &near).is_empty());
        // The newcomer's rig: 400 kg payload, an 80 Hz valve.
        let mut other = base.clone();
        other.mass.payload_kg = 400.0;
        other.valve.natural_freq_hz = 80.0;
        let d = rig_differences(&base, &other);
        let what: Vec<&str> = d.iter().map(|x| x.what).collect();
        assert_eq!(
            what,
            [
                "moving mass",
                "valve natural frequency",
                "oil-column frequency"
            ]
        );
        assert_eq!((d[0].design, d[0].rig), (540.0, 790.0));
        assert_eq!((d[1].design, d[1].rig), (120.0, 80.0));
        // The oil column's frequency falls as the square root of the mass.
        let ratio = d[2].rig / d[2].design;
        assert!((ratio - (540.0f64 / 790.0).sqrt()).abs() < 0.02, "{ratio}");
        assert!(
            d[0].to_string()
                .contains("540.0 kg in the design, 790.0 kg on this rig (+46 %)")
        );
        // A specimen counts in the moving mass.
        let mut loaded = base.clone();
        loaded.specimen.mass_kg = 100.0;
        assert_eq!(rig_differences(&base, &loaded)[0].rig, 640.0);
    }
}
