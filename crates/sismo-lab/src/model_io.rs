//! Model JSON files: the identified model with its fit diagnostics written, and
//! a model file read back and checked (as a model, or as a plant).

use crate::LabError;
use serde::Serialize;
use sismo_core::C64;
use sismo_core::ident::FitReport;
use sismo_core::model_file::ModelFile;
use std::path::Path;

type Result<T> = std::result::Result<T, LabError>;

fn user(msg: String) -> LabError {
    LabError::Input(msg)
}

#[derive(Serialize)]
struct Stage {
    max_rel_error: f64,
    rms_rel_error: f64,
}

#[derive(Serialize)]
struct FitInfo {
    nb: usize,
    na: usize,
    input_delay_samples: usize,
    b_z_inverse: Vec<f64>,
    a_z_inverse: Vec<f64>,
    band_used_hz: [f64; 2],
    points_used: usize,
    averages: usize,
    max_rel_error: f64,
    rms_rel_error: f64,
    levy: Stage,
    sanathanan_koerner: Stage,
    refined: Stage,
    refine_steps: usize,
    stable: bool,
    stability_enforced: bool,
    cond_estimate: f64,
}

#[derive(Serialize)]
struct Out<'a> {
    #[serde(flatten)]
    model: &'a ModelFile,
    gain: f64,
    zeros: Vec<[f64; 2]>,
    poles: Vec<[f64; 2]>,
    nmp_zeros: Vec<[f64; 2]>,
    dc_gain: Option<f64>,
    fit: FitInfo,
}

fn pairs(v: &[C64]) -> Vec<[f64; 2]> {
    v.iter().map(|c| [c.re, c.im]).collect()
}

/// Writes an identified model: `fs`, `num`, `den` (delay folded in, scipy-readable),
/// then zeros/poles/gain and the fit diagnostics.
pub fn write_identified(path: &Path, r: &FitReport, averages: usize) -> Result<()> {
    let tf = r.model.to_tf();
    let mf = ModelFile::from_tf(&tf).map_err(|source| LabError::Core {
        context: format!("writing the model {}", path.display()),
        source,
    })?;
    let zpk = r.model.to_zpk();
    let s = |e: &sismo_core::ident::StageErrors| Stage {
        max_rel_error: e.max_rel,
        rms_rel_error: e.rms_rel,
    };
    let out = Out {
        model: &mf,
        gain: zpk.gain,
        zeros: pairs(&r.zeros),
        poles: pairs(&r.poles),
        nmp_zeros: pairs(&r.nmp_zeros),
        dc_gain: zpk.dc_gain(),
        fit: FitInfo {
            nb: r.model.b.len() - 1,
            na: r.model.a.len() - 1,
            input_delay_samples: r.model.delay,
            b_z_inverse: r.model.b.clone(),
            a_z_inverse: r.model.a.clone(),
            band_used_hz: [r.band_used_hz.0, r.band_used_hz.1],
            points_used: r.points_used,
            averages,
            max_rel_error: r.max_rel_error,
            rms_rel_error: r.rms_rel_error,
            levy: s(&r.stages[0]),
            sanathanan_koerner: s(&r.stages[1]),
            refined: s(&r.stages[2]),
            refine_steps: r.refine_steps,
            stable: r.stable,
            stability_enforced: r.stability_enforced,
            cond_estimate: r.cond_estimate,
        },
    };
    crate::documents::write_json(path, &out)
}

/// Reads and validates a model file (fields beyond fs/num/den/delay/preview are
/// ignored). Errors name the file and what to fix.
pub fn read_model(path: &Path) -> Result<ModelFile> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| user(format!("cannot read {}: {e}", path.display())))?;
    let mf: ModelFile = serde_json::from_str(&text).map_err(|e| {
        user(format!(
            "{}: not a model file ({e}); expected {{\"fs\": ..., \"num\": [...], \"den\": [...]}} \
             with finite numbers (JSON has no NaN)",
            path.display()
        ))
    })?;
    mf.to_tf()
        .map_err(|e| user(format!("{}: {e}", path.display())))?;
    Ok(mf)
}

/// The model of a file as zeros/poles/gain with its delay folded in; refuses
/// preview (a plant cannot respond before it is driven).
pub fn read_plant(path: &Path) -> Result<sismo_core::tf::Zpk> {
    let mf = read_model(path)?;
    if mf.preview > mf.delay {
        return Err(user(format!(
            "{}: has \"preview\": {}; a plant model cannot need future input",
            path.display(),
            mf.preview
        )));
    }
    let tf = mf
        .to_causal_tf()
        .map_err(|e| user(format!("{}: {e}", path.display())))?;
    if tf.num.iter().all(|v| *v == 0.0) {
        return Err(user(format!("{}: the numerator is zero", path.display())));
    }
    if !tf.is_proper() {
        return Err(user(format!(
            "{}: the model is improper (numerator degree {} above denominator degree {}); \
             a physical plant cannot respond before it is driven",
            path.display(),
            tf.num.len() - 1,
            tf.den.len() - 1
        )));
    }
    Ok(tf.to_zpk())
}
