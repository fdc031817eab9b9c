//! The file parsers of sismo-core on arbitrary text and on structured mutations of
//! valid files (10,000 cases each): never a panic, a result within the documented
//! bounds, and errors that say what was wrong.

use proptest::prelude::*;
use sismo_core::model_file::ModelFile;
use sismo_core::signal::{MAX_RECORD_SAMPLES, parse_at2};

const EL_CENTRO: &str =
    include_str!("../../../assets/ground-motions/RSN6_IMPVALL.I_I-ELC180-hor1.AT2");

/// Replacement tokens that probe the bounds: huge, tiny, negative, not numbers.
fn token() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("1e300".to_string()),
        Just("-1".to_string()),
        Just("0".to_string()),
        Just("5e-324".to_string()),
        Just("NaN".to_string()),
        Just("inf".to_string()),
        Just("18446744073709551615".to_string()),
        Just("999999999999".to_string()),
        Just("".to_string()),
        Just("x".to_string()),
        any::<f64>().prop_map(|v| format!("{v:e}")),
        any::<u64>().prop_map(|v| v.to_string()),
    ]
}

/// The El Centro file with one of its first lines' tokens replaced, lines dropped
/// or the text cut.
fn mutated_at2() -> impl Strategy<Value = String> {
    (0usize..6, 0usize..12, token(), any::<usize>(), 0u8..3).prop_map(
        |(line, tok, rep, cut, how)| {
            let lines: Vec<&str> = EL_CENTRO.lines().take(40).collect();
            let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
            match how {
                0 => {
                    let words: Vec<String> = out[line]
                        .split_inclusive([' ', ',', '='])
                        .map(String::from)
                        .collect();
                    if !words.is_empty() {
                        let mut w = words.clone();
                        let i = tok % w.len();
                        w[i] = format!("{rep} ");
                        out[line] = w.concat();
                    }
                }
                1 => {
                    out.remove(line % out.len());
                }
                _ => {
                    let text = out.join("\n");
                    let c = cut % (text.len() + 1);
                    let c = (0..=c)
                        .rev()
                        .find(|&i| text.is_char_boundary(i))
                        .unwrap_or(0);
                    return text[..c].to_string();
                }
            }
            out.join("\n")
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 10_000, ..ProptestConfig::default() })]

    #[test]
    fn at2_never_panics_on_arbitrary_text(text in "\\PC{0,400}") {
        if let Err(e) = parse_at2(&text) {
            prop_assert!(e.to_string().contains("AT2"), "{e}");
        }
    }

    #[test]
    fn at2_mutations_are_refused_or_stay_within_the_bounds(text in mutated_at2()) {
        match parse_at2(&text) {
            Ok(r) => {
                prop_assert!(r.values_g.len() <= MAX_RECORD_SAMPLES);
                prop_assert!(r.dt.is_finite() && r.dt > 0.0);
                prop_assert!(r.values_g.iter().all(|v| v.is_finite()));
            }
            Err(e) => prop_assert!(e.to_string().contains("AT2"), "{e}"),
        }
    }

    #[test]
    fn model_files_never_panic_and_valid_ones_are_finite(
        fs in token(), num in proptest::collection::vec(token(), 0..8),
        den in proptest::collection::vec(token(), 0..8), delay in token(),
    ) {
        let list = |v: &[String]| v.join(", ");
        let text = format!(r#"{{"fs": {fs}, "num": [{}], "den": [{}], "delay": {delay}}}"#, list(&num), list(&den));
        if let Ok(m) = serde_json::from_str::<ModelFile>(&text)
            && m.to_tf().is_ok()
        {
            prop_assert!(m.fs.is_finite() && m.fs > 0.0);
            prop_assert!(m.num.iter().chain(&m.den).all(|v| v.is_finite()));
        }
    }
}
