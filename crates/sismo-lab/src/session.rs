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
//! use sismo_lab::session::{DesignSource, RigChoice, RunRequest, plan};
//! let spec = ReferenceSpec { time_scale: 0.5, ..ReferenceSpec::new(Shape::Record(Record::ElCentro)) };
//! let request = RunRequest {
//!     controller: ControllerKind::Precision,
//!     design: DesignSource::File("design.json".into()),
//!     rig: RigChoice::DesignsOwn,
//!     reference: spec,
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
    /// The controller.
    pub controller: ControllerKind,
    /// The design.
    pub design: DesignSource,
    /// The rig.
    pub rig: RigChoice,
    /// The reference.
    pub reference: ReferenceSpec,
}

/// A request checked: everything but the design, which may still have to be made.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The controller.
    pub kind: ControllerKind,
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
    let gsig = design.map_or(settings.gsig, |d| d.tvc.gsig);
    let gi = design.map_or(settings.generator_inverse, |d| d.generator_inverse);
    let fs = params.simulation.sample_rate_hz;
    let reference = build(&request.reference, fs)?;
    let kind = request.controller;
    let preview = check_against(
        &params.limits,
        fs,
        &reference,
        &[commanded_generator(gsig, gi, kind)],
    )?;
    Ok(Plan {
        kind,
        params,
        rig_desc,
        reference,
        preview,
        loaded,
        settings,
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
        Ok(Prepared {
            kind: self.kind,
            params: self.params,
            rig_desc: self.rig_desc,
            reference: self.reference,
            preview: self.preview,
            design,
            design_file,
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
