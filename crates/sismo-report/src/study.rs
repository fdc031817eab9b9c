//! The figures of `sismo study`: each controller's RMS index across the rig
//! variants, one figure per reference.

use crate::ReportError;
use crate::figures::{self as plots, Line};
use sismo_lab::documents::StudyDocument;
use std::path::Path;

/// Draws `out/study_<reference>.png|svg` for every reference with a case that
/// ran (the unstable and failed ones are left out, and the title says how many).
pub fn figures(out: &Path, doc: &StudyDocument) -> Result<(), ReportError> {
    for r in &doc.study.references {
        let name = r.name.as_str();
        let mut series: Vec<(String, Vec<f64>, Vec<f64>)> = Vec::new();
        let left_out = doc
            .cases
            .iter()
            .filter(|x| x.reference == r.name && x.failure.is_some())
            .count();
        for c in &doc.study.controllers {
            let (x, y): (Vec<f64>, Vec<f64>) = doc
                .cases
                .iter()
                .filter(|x| x.reference == r.name && x.controller == *c && x.failure.is_none())
                .filter_map(|x| Some((x.variant as f64, 100.0 * x.rms_index?)))
                .unzip();
            if !x.is_empty() {
                series.push((c.clone(), x, y));
            }
        }
        if series.is_empty() {
            continue;
        }
        let lines: Vec<Line> = series
            .iter()
            .map(|(n, x, y)| Line { name: n, x, y })
            .collect();
        // The variants where a case was left out (unstable or failed), once each.
        let mut marked: Vec<f64> = doc
            .cases
            .iter()
            .filter(|x| x.reference == r.name && x.failure.is_some())
            .map(|x| x.variant as f64)
            .collect();
        marked.sort_by(f64::total_cmp);
        marked.dedup();
        let stem: String = name
            .chars()
            .map(|ch| {
                if ch.is_ascii_alphanumeric() || ch == '-' {
                    ch
                } else {
                    '_'
                }
            })
            .collect();
        plots::markers(
            &out.join(format!("study_{stem}")),
            &if left_out == 0 {
                format!("{name}: RMS index on each rig variant (0 = nominal)")
            } else {
                format!(
                    "{name}: RMS index per rig variant (0 = nominal; {left_out} unstable cases left out, marked ×)"
                )
            },
            "variant",
            "RMS index (eq. 27, measured), %",
            &lines,
            &marked,
            "unstable (left out)",
        )?;
    }
    Ok(())
}
