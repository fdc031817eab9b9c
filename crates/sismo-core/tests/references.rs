//! References: PEER AT2 import (both embedded records and malformed variants),
//! synthetic references, resampling, and the limits preview.

use sismo_core::control::{Gsig, Limit, preview_limits};
use sismo_core::signal::{Level, multisine, parse_at2, random, resample, sine, sweep};

fn asset(name: &str) -> String {
    let p = format!(
        "{}/../../assets/ground-motions/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::read_to_string(p).unwrap()
}

#[test]
fn both_embedded_records_parse() {
    let elc = parse_at2(&asset("RSN6_IMPVALL.I_I-ELC180-hor1.AT2")).unwrap();
    assert_eq!(elc.values_g.len(), 5372);
    assert_eq!(elc.dt, 0.01);
    assert!(elc.event.contains("El Centro"));
    let pga = elc.values_g.iter().map(|v| v.abs()).fold(0.0, f64::max);
    assert!((pga - 0.28).abs() < 0.02, "El Centro 180° PGA {pga} g");
    let nr = parse_at2(&asset("RSN1690_NORTH151_SYL360-hor2.AT2")).unwrap();
    assert_eq!(nr.values_g.len(), 1000);
    assert_eq!(nr.dt, 0.02);
}

#[test]
fn line_endings_and_the_old_fourth_line_are_accepted() {
    let crlf = asset("RSN1690_NORTH151_SYL360-hor2.AT2").replace('\n', "\r\n");
    let lf = asset("RSN6_IMPVALL.I_I-ELC180-hor1.AT2").replace("\r\n", "\n");
    assert_eq!(parse_at2(&crlf).unwrap().values_g.len(), 1000);
    assert_eq!(parse_at2(&lf).unwrap().values_g.len(), 5372);
    let old = "PEER\nEvent\nACCELERATION TIME SERIES IN UNITS OF G\n    4    0.0050    NPTS, DT\n 1.0E-02 2.0E-02\n 3.0E-02 -4.0E-02\n";
    let r = parse_at2(old).unwrap();
    assert_eq!(r.dt, 0.005);
    assert_eq!(r.values_g, vec![0.01, 0.02, 0.03, -0.04]);
}

#[test]
fn malformed_records_are_refused_with_the_line() {
    let head = "PEER\nEvent\nACCELERATION TIME SERIES IN UNITS OF G\nNPTS=   3, DT=   .0100 SEC\n";
    let e = parse_at2(&format!("{head} .1E-01 .2E-01\n"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("NPTS = 3") && e.contains("2 values"), "{e}");
    let e = parse_at2(&format!("{head} .1E-01 abc .2E-01\n"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 5") && e.contains("'abc'"), "{e}");
    let e = parse_at2("PEER\nEvent\n").unwrap_err().to_string();
    assert!(e.contains("4 lines"), "{e}");
    let e = parse_at2("PEER\nEvent\nUNITS OF G\nsomething else\n1\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 4"), "{e}");
    let e = parse_at2("PEER\nEvent\nUNITS OF G\nNPTS= 1, DT= -0.01 SEC\n1\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("DT"), "{e}");
    let e = parse_at2("PEER\nEvent\nVELOCITY IN CM/S\nNPTS= 1, DT= 0.01 SEC\n1\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("units of g"), "{e}");
}

#[test]
fn synthetic_references_have_their_level_band_and_length() {
    let fs = 1000.0;
    let r = random(fs, 10.0, 2.0, 45.0, Level::Peak(4.9), 0.25, 3).unwrap();
    assert_eq!(r.len(), 10_000);
    assert!((r.iter().map(|v| v.abs()).fold(0.0, f64::max) - 4.9).abs() < 1e-12);
    assert_eq!(r[0], 0.0);
    let m = multisine(fs, 4.0, 2.0, 1.0, 100.0, Level::Rms(1.0)).unwrap();
    let rms = (m.iter().map(|v| v * v).sum::<f64>() / m.len() as f64).sqrt();
    assert!((rms - 1.0).abs() < 1e-12);
    // Schroeder phases keep the crest factor low (about 1.8 on 1-100 Hz).
    let crest = m.iter().map(|v| v.abs()).fold(0.0, f64::max) / rms;
    assert!(crest < 2.2, "crest factor {crest}");
    let s = sine(fs, 2.0, 10.0, 3.0, 0.1).unwrap();
    assert!((s.iter().map(|v| v.abs()).fold(0.0, f64::max) - 3.0).abs() < 1e-3);
    let w = sweep(fs, 5.0, 1.0, 50.0, 1.0, 0.1).unwrap();
    assert_eq!(w.len(), 5000);
    assert!(random(fs, 10.0, 2.0, 600.0, Level::Peak(1.0), 0.1, 1).is_err());
}

#[test]
fn resampling_keeps_a_band_limited_signal() {
    // A 3 Hz sine sampled at 100 Hz, resampled to 1 kHz, matches the sine.
    let x: Vec<f64> = (0..200)
        .map(|k| (2.0 * std::f64::consts::PI * 3.0 * k as f64 / 100.0).sin())
        .collect();
    let y = resample(&x, 0.01, 1000.0).unwrap();
    assert_eq!(y.len(), 2000);
    for (k, v) in y.iter().enumerate() {
        let want = (2.0 * std::f64::consts::PI * 3.0 * k as f64 / 1000.0).sin();
        assert!((v - want).abs() < 1e-9, "{k}: {v} vs {want}");
    }
}

#[test]
fn limits_preview_names_the_binding_limit_and_the_scale() {
    let fs = 1000.0;
    // 0.3 Hz, 2 m/s²: the generator asks for far more than 100 mm.
    let s = sine(fs, 20.0, 0.3, 2.0, 2.0).unwrap();
    let pv = preview_limits(&s, fs, Gsig::DAMPED, 0.1, 0.34, 19.6).unwrap();
    assert!(!pv.fits());
    assert_eq!(pv.binding, Limit::Stroke);
    let scaled: Vec<f64> = s.iter().map(|v| v * pv.scale_to_fit).collect();
    let pv2 = preview_limits(&scaled, fs, Gsig::DAMPED, 0.1, 0.34, 19.6).unwrap();
    assert!((pv2.peak_disp_m - 0.1).abs() < 1e-9);
    assert!(pv2.fits());
}
