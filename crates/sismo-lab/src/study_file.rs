//! A study file (TOML) and the plan it makes: which controllers, which
//! references, which rig variants — checked before anything runs. Without a
//! file, [`StudyFile::default_study`] is the study `sismo study` runs.
//!
//! Keys: `controllers = ["tvc", …]`, `variants = N`, `seed = S`, `noise_seed = S`,
//! `[[reference]]` tables (`name`, and `reference`, `band`, `peak` (g), `rms` (g),
//! `duration` (s), `frequency` (Hz), `time_scale`, `seed`; a record file is found
//! beside the study file), and either `[ranges]` (parameter = [lo, hi], drawn) or
//! `[grid]` (parameter = [v1, v2, …], every combination).

use crate::LabError;
use crate::controllers::{ControllerKind, available};
use crate::design::Design;
use crate::documents::{
    CaseRow, NamedReference, StudyDocument, StudyHeader, UnstableWhen, parameter_docs,
};
use crate::reference::Reference;
use crate::reference::{ReferenceSpec, Shape, parse_band};
use crate::study::{
    Parameter, Variant, default_ranges_for, draw_variants, grid_variants, nominal_value,
};
use crate::study::{apply, matrix, run_cases};
use serde::Deserialize;
use sismo_core::plant::RigParams;
use sismo_core::signal::{G, Level};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Most variants a study draws or a grid makes, beside the nominal rig.
pub const MAX_VARIANTS: usize = 10_000;

/// A study file.
#[derive(Debug, Default, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyFile {
    /// The controllers, by name [default: tvc, ffinv, proposed, precision].
    pub controllers: Option<Vec<String>>,
    /// Variants drawn over the ranges [default: 16].
    pub variants: Option<usize>,
    /// Seed of the draw [default: 1].
    pub seed: Option<u64>,
    /// Seed of the sensors' noise [default: 7].
    pub noise_seed: Option<u64>,
    /// The references [default: random 2–45 Hz and El Centro ×0.5, 0.5 g].
    #[serde(default)]
    pub reference: Vec<StudyReference>,
    /// Parameter = [lo, hi]: variants drawn uniformly [default: ranges relative
    /// to the nominal rig, [`default_ranges_for`]].
    pub ranges: Option<BTreeMap<String, [f64; 2]>>,
    /// Parameter = [v1, v2, …]: every combination.
    pub grid: Option<BTreeMap<String, Vec<f64>>>,
}

/// A reference of a study file: a name and a reference's options.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyReference {
    /// The study's name for it (figures and rows are named after it).
    pub name: String,
    /// random, multisine, sine, sweep, elcentro, northridge or a record file.
    pub reference: String,
    /// `LO,HI` in Hz [default: 2,45].
    pub band: Option<String>,
    /// Peak, g.
    pub peak: Option<f64>,
    /// RMS, g.
    pub rms: Option<f64>,
    /// Length of a synthetic reference, s [default: 10].
    pub duration: Option<f64>,
    /// Frequency of a sine, Hz [default: 10].
    pub frequency: Option<f64>,
    /// Time scale of a record [default: 1].
    pub time_scale: Option<f64>,
    /// Seed of a random reference [default: 1].
    pub seed: Option<u64>,
    /// The unit of a CSV record's acceleration column (`g`, `m/s2`, `cm/s2`,
    /// `mm/s2`), overriding its header [default: the header's].
    pub units: Option<String>,
}

impl StudyReference {
    /// The reference to build, a record file found beside the study file (in
    /// `dir`) before the working folder.
    pub fn spec(&self, dir: &Path) -> Result<ReferenceSpec, LabError> {
        let beside = dir.join(&self.reference);
        let name = if beside.is_file() {
            beside.display().to_string()
        } else {
            self.reference.clone()
        };
        let band = self.band.as_deref().unwrap_or("2,45");
        let band_hz = parse_band(band).ok_or_else(|| LabError::Setting {
            name: "band",
            allowed: "LO,HI in Hz with 0 ≤ LO < HI".into(),
            value: band.into(),
        })?;
        let units = self
            .units
            .as_deref()
            .map(|u| {
                u.parse::<crate::reference::AccelUnit>()
                    .map_err(|_| LabError::Setting {
                        name: "units",
                        allowed: crate::reference::AccelUnit::NAMES.into(),
                        value: u.into(),
                    })
            })
            .transpose()?;
        Ok(ReferenceSpec {
            units,
            shape: Shape::named(
                &name,
                band_hz,
                self.frequency.unwrap_or(10.0),
                self.seed.unwrap_or(1),
            ),
            level: match (self.peak, self.rms) {
                (Some(p), _) => Some(Level::Peak(p * G)),
                (None, Some(r)) => Some(Level::Rms(r * G)),
                (None, None) => None,
            },
            duration_s: self.duration.unwrap_or(10.0),
            time_scale: self.time_scale.unwrap_or(1.0),
        })
    }
}

/// What a study asks, checked: the controllers, the references and the variants
/// (variant 0 the nominal rig).
#[derive(Debug, Clone, PartialEq)]
pub struct StudyPlan {
    /// The controllers.
    pub controllers: Vec<ControllerKind>,
    /// The references, each named once.
    pub references: Vec<StudyReference>,
    /// The variants.
    pub variants: Vec<Variant>,
    /// Seed of the sensors' noise.
    pub noise_seed: u64,
    /// What the plan lets through that a lab should know (a range that leaves
    /// the nominal rig out).
    pub warnings: Vec<String>,
}

impl StudyFile {
    /// Reads a study file; returns it and the folder it is in. Errors name the
    /// file, and the line and key that is wrong.
    pub fn read(path: &Path) -> Result<(StudyFile, PathBuf), LabError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| LabError::Input(format!("cannot read {}: {e}", path.display())))?;
        let f: StudyFile = toml::from_str(&text)
            .map_err(|e| LabError::Input(format!("{}: {e}", path.display())))?;
        Ok((f, path.parent().map(Path::to_path_buf).unwrap_or_default()))
    }

    /// The default study: tvc, ffinv, proposed and precision; random 2–45 Hz
    /// 0.5 g 10 s and El Centro ×0.5 at 0.5 g; 16 variants drawn (seed 1) over
    /// ranges relative to the nominal rig ([`default_ranges_for`]); noise seed 7.
    pub fn default_study() -> StudyFile {
        let r = |name: &str, reference: &str, time_scale: f64| StudyReference {
            name: name.into(),
            reference: reference.into(),
            band: Some("2,45".into()),
            peak: Some(0.5),
            rms: None,
            duration: Some(10.0),
            frequency: None,
            time_scale: Some(time_scale),
            seed: Some(1),
            units: None,
        };
        StudyFile {
            controllers: Some(
                ["tvc", "ffinv", "proposed", "precision"]
                    .map(String::from)
                    .to_vec(),
            ),
            variants: Some(16),
            seed: Some(1),
            noise_seed: Some(crate::settings::defaults::NOISE_SEED),
            reference: vec![r("random", "random", 1.0), r("elcentro", "elcentro", 0.5)],
            ranges: None,
            grid: None,
        }
    }

    /// The plan: what the file leaves out from the default study, `variants`
    /// (if given) in place of the file's count. Refuses an unknown controller,
    /// none at all, a reference name empty or given twice, ranges and a grid
    /// together, and more than [`MAX_VARIANTS`] variants. Ranges left out are
    /// relative to `nominal`; a file's range or grid that leaves the nominal
    /// value out is let through with a warning.
    pub fn plan(
        &self,
        variants: Option<usize>,
        nominal: &RigParams,
    ) -> Result<StudyPlan, LabError> {
        let defaults = StudyFile::default_study();
        let controllers: Vec<ControllerKind> = self
            .controllers
            .clone()
            .or(defaults.controllers)
            .unwrap_or_default()
            .iter()
            .map(|c| {
                ControllerKind::parse(c)
                    .map_err(|e| LabError::Settings(format!("study: controller '{c}': {e}")))
            })
            .collect::<Result<_, _>>()?;
        if controllers.is_empty() {
            return Err(LabError::Settings("study: no controllers".into()));
        }
        let references = if self.reference.is_empty() {
            defaults.reference
        } else {
            self.reference.clone()
        };
        for (i, r) in references.iter().enumerate() {
            if references[..i].iter().any(|o| o.name == r.name) || r.name.is_empty() {
                return Err(LabError::Settings(format!(
                    "study: the reference name '{}' is empty or given twice; name each [[reference]] once",
                    r.name
                )));
            }
        }
        let n = variants.or(self.variants).unwrap_or(16);
        if n > MAX_VARIANTS {
            return Err(LabError::Setting {
                name: "variants",
                allowed: format!("0–{MAX_VARIANTS}"),
                value: n.to_string(),
            });
        }
        let seed = self.seed.unwrap_or(1);
        let variants = match (&self.ranges, &self.grid) {
            (Some(_), Some(_)) => {
                return Err(LabError::Settings(
                    "study: give [ranges] or [grid], not both".into(),
                ));
            }
            (_, Some(g)) => grid_variants(g)?,
            (Some(r), None) => draw_variants(r, n, seed)?,
            (None, None) => draw_variants(&default_ranges_for(nominal), n, seed)?,
        };
        let mut warnings = Vec::new();
        let spans: Vec<(String, f64, f64)> = match (&self.ranges, &self.grid) {
            (_, Some(g)) => g
                .iter()
                .map(|(k, v)| {
                    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
                    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    (k.clone(), lo, hi)
                })
                .collect(),
            (Some(r), None) => r
                .iter()
                .map(|(k, [lo, hi])| (k.clone(), *lo, *hi))
                .collect(),
            (None, None) => Vec::new(),
        };
        for (name, lo, hi) in spans {
            let Ok(p) = name.parse::<Parameter>() else {
                continue;
            };
            let v = nominal_value(p, nominal);
            if !(lo <= v && v <= hi) {
                warnings.push(format!(
                    "study: {name} spans {lo}–{hi} but the nominal rig's is {v}: every variant {} than the nominal rig, which the figures will show as the design's fragility or margin",
                    if hi < v { "is lower" } else { "is higher" }
                ));
            }
        }
        if variants.len() > MAX_VARIANTS + 1 {
            return Err(LabError::Settings(format!(
                "study: the grid makes {} variants; at most {MAX_VARIANTS}",
                variants.len() - 1
            )));
        }
        Ok(StudyPlan {
            controllers,
            references,
            variants,
            noise_seed: self
                .noise_seed
                .unwrap_or(crate::settings::defaults::NOISE_SEED),
            warnings,
        })
    }
}

/// Where and how a plan is played: the nominal rig and its design, the
/// references built from the plan's (in its order), which shard, on how many
/// threads.
pub struct StudyRun<'a> {
    /// The nominal rig (variant 0; the others change it).
    pub nominal: &'a RigParams,
    /// The rig, as described.
    pub rig: String,
    /// The design, made on the nominal rig.
    pub design: &'a Design,
    /// The design, as described.
    pub design_desc: String,
    /// The plan's references, built at the rig's rate, in the plan's order.
    pub references: Vec<Reference>,
    /// Shard `(K, N)`: every N-th case from the K-th (K from 1); none for all.
    pub shard: Option<(usize, usize)>,
    /// Threads (0: every core).
    pub threads: usize,
    /// What was let through that a lab must know, for the document.
    pub warnings: Vec<String>,
}

impl StudyPlan {
    /// Plays the plan's cases (or one shard of them) on the variants' twins and
    /// returns the study's document; `progress` hears each case. Refuses a
    /// controller the design does not offer and a design for another rate.
    pub fn run(
        &self,
        r: StudyRun<'_>,
        progress: &(dyn Fn() + Sync),
    ) -> Result<StudyDocument, LabError> {
        let offered = available(r.design);
        if let Some(k) = self.controllers.iter().find(|k| !offered.contains(k)) {
            return Err(LabError::Refused(format!(
                "study: the design offers no {} (it offers {})",
                k.name(),
                offered
                    .iter()
                    .map(|k| k.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        let fs = r.nominal.simulation.sample_rate_hz;
        if (r.design.fs - fs).abs() > 1e-9 * fs {
            return Err(LabError::Refused(format!(
                "the design is for {} Hz but the rig runs at {fs} Hz; make a design for this rig",
                r.design.fs
            )));
        }
        if r.references.len() != self.references.len() {
            return Err(LabError::Internal(format!(
                "study: {} references built for a plan of {}",
                r.references.len(),
                self.references.len()
            )));
        }
        let rigs: Vec<RigParams> = self
            .variants
            .iter()
            .map(|v| apply(r.nominal, v))
            .collect::<Result<_, _>>()?;
        let all = matrix(self.variants.len(), r.references.len(), &self.controllers);
        let total = all.len();
        let cases: Vec<_> = match r.shard {
            Some((k, n)) => all.into_iter().filter(|c| c.index % n == k - 1).collect(),
            None => all,
        };
        let values: Vec<Vec<f64>> = r.references.iter().map(|x| x.values.clone()).collect();
        let results = run_cases(
            r.design,
            &rigs,
            &values,
            &cases,
            r.threads,
            self.noise_seed,
            progress,
        )?;
        let names: Vec<String> = self.references.iter().map(|x| x.name.clone()).collect();
        let header = StudyHeader {
            rig: r.rig,
            design: r.design_desc,
            controllers: self
                .controllers
                .iter()
                .map(|k| k.name().to_string())
                .collect(),
            references: names
                .iter()
                .zip(&r.references)
                .map(|(name, built)| NamedReference {
                    name: name.clone(),
                    description: built.description.clone(),
                })
                .collect(),
            parameters: parameter_docs(),
            variants: self.variants.clone(),
            noise_seed: self.noise_seed,
            cases: total,
            unstable_when: UnstableWhen::library(),
            warnings: r.warnings,
        };
        let rows: Vec<CaseRow> = results.iter().map(|c| CaseRow::of(c, &names)).collect();
        Ok(StudyDocument::new(
            header,
            rows,
            r.shard.map(|(k, n)| format!("{k}/{n}")),
        ))
    }

    /// Cases of the whole study.
    pub fn cases(&self) -> usize {
        self.variants.len() * self.references.len() * self.controllers.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_study_names_only_known_parameters() {
        let d = StudyFile::default_study();
        let plan = d.plan(Some(3), &RigParams::default()).unwrap();
        assert_eq!(plan.variants.len(), 4);
        assert!(plan.variants[0].values.is_empty());
        assert!(
            d.ranges.is_none(),
            "the default ranges follow the nominal rig"
        );
        for (k, [lo, hi]) in default_ranges_for(&RigParams::default()) {
            k.parse::<Parameter>().unwrap();
            for x in &plan.variants[1..] {
                assert!((lo..=hi).contains(&x.values[&k]), "{k}");
            }
        }
        assert_eq!(plan.controllers.len(), 4);
        assert_eq!(plan.noise_seed, 7);
    }

    #[test]
    fn a_plan_refuses_what_cannot_run() {
        let file = |text: &str| -> StudyFile { toml::from_str(text).unwrap() };
        let refused = |f: StudyFile, n: Option<usize>| {
            f.plan(n, &RigParams::default()).unwrap_err().to_string()
        };
        assert!(refused(file("controllers = []"), None).contains("no controllers"));
        assert!(refused(file("controllers = [\"fast\"]"), None).contains("controller 'fast'"));
        assert!(
            refused(StudyFile::default(), Some(10_001)).contains("variants must lie in 0–10000")
        );
        let twice = "[[reference]]\nname = \"a\"\nreference = \"random\"\n[[reference]]\nname = \"a\"\nreference = \"sine\"\n";
        assert!(refused(file(twice), None).contains("given twice"));
        let both = "[ranges]\npayload_kg = [0, 1]\n[grid]\npayload_kg = [0, 1]\n";
        assert!(refused(file(both), None).contains("not both"));
        // A grid makes every combination, beside the nominal rig.
        let grid = file("[grid]\npayload_kg = [0, 100, 200]\nfriction_scale = [1, 2]\n");
        assert_eq!(
            grid.plan(None, &RigParams::default())
                .unwrap()
                .variants
                .len(),
            7
        );
    }

    #[test]
    fn a_study_reference_is_the_reference_its_options_describe() {
        let r: StudyReference =
            toml::from_str("name = \"s\"\nreference = \"sweep\"\nband = \"1,20\"\npeak = 0.2\n")
                .unwrap();
        let spec = r.spec(Path::new("")).unwrap();
        assert_eq!(
            spec.shape,
            Shape::Sweep {
                band_hz: (1.0, 20.0)
            }
        );
        assert_eq!(spec.level, Some(Level::Peak(0.2 * G)));
        let bad: StudyReference =
            toml::from_str("name = \"s\"\nreference = \"random\"\nband = \"20,1\"\n").unwrap();
        assert!(
            bad.spec(Path::new(""))
                .unwrap_err()
                .to_string()
                .contains("band must lie in")
        );
    }

    /// The default ranges follow the nominal rig: on a 400 kg-payload table the
    /// payloads drawn lie around 400 kg, not below it; a file's range that leaves
    /// the nominal value out is warned about, one that holds it is not.
    #[test]
    fn default_ranges_hold_the_nominal_rig_and_a_range_beside_it_is_warned_about() {
        let mut heavy = RigParams::default();
        heavy.mass.payload_kg = 400.0;
        let plan = StudyFile::default_study().plan(Some(64), &heavy).unwrap();
        assert!(plan.warnings.is_empty(), "{:?}", plan.warnings);
        let payloads: Vec<f64> = plan.variants[1..]
            .iter()
            .map(|v| v.values["payload_kg"])
            .collect();
        let moving = heavy.moving_mass();
        assert!(
            payloads
                .iter()
                .all(|p| (400.0 - 0.5 * moving..=400.0 + 0.5 * moving).contains(p))
        );
        let below = payloads.iter().filter(|p| **p < 400.0).count();
        assert!((16..=48).contains(&below), "{below} of 64 below nominal");
        for (name, range) in crate::study::default_ranges_for(&heavy) {
            let v = nominal_value(name.parse().unwrap(), &heavy);
            assert!(
                range[0] <= v && v <= range[1],
                "{name} {range:?} leaves out {v}"
            );
        }
        let file = |ranges: &[(&str, [f64; 2])]| StudyFile {
            ranges: Some(ranges.iter().map(|(k, r)| (k.to_string(), *r)).collect()),
            ..StudyFile::default()
        };
        let plan = file(&[("payload_kg", [0.0, 300.0])])
            .plan(Some(2), &heavy)
            .unwrap();
        assert_eq!(plan.warnings.len(), 1, "{:?}", plan.warnings);
        assert!(plan.warnings[0].contains("payload_kg spans 0–300 but the nominal rig's is 400"));
        assert!(plan.warnings[0].contains("is lower"));
        let plan = file(&[
            ("payload_kg", [300.0, 500.0]),
            ("friction_scale", [1.2, 2.0]),
        ])
        .plan(Some(2), &heavy)
        .unwrap();
        assert_eq!(plan.warnings.len(), 1, "{:?}", plan.warnings);
        assert!(plan.warnings[0].contains("friction_scale"));
    }
}
