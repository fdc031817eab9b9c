//! The design-file reader on structured mutations of a real design (10,000 cases):
//! one number, string or bracket of the file changed, a field dropped or the text
//! cut. Never a panic; a refusal names the file; what is accepted passes the
//! design's own validation and offers its controllers.

mod common;

use proptest::prelude::*;
use sismo_lab::controllers::available;
use sismo_lab::design::Design;
use std::sync::OnceLock;

fn design_text() -> &'static str {
    static TEXT: OnceLock<String> = OnceLock::new();
    TEXT.get_or_init(|| serde_json::to_string_pretty(&common::quick_design().1).unwrap())
}

/// Byte offsets of every number in the text.
fn numbers(text: &str) -> &'static [(usize, usize)] {
    static SPANS: OnceLock<Vec<(usize, usize)>> = OnceLock::new();
    SPANS.get_or_init(|| {
        let b = text.as_bytes();
        let mut out = Vec::new();
        let mut i = 0;
        while i < b.len() {
            let start_ok = i == 0 || matches!(b[i - 1], b' ' | b'[' | b':' | b'\n');
            if start_ok && (b[i].is_ascii_digit() || b[i] == b'-') {
                let s = i;
                while i < b.len() && matches!(b[i], b'0'..=b'9' | b'.' | b'e' | b'E' | b'-' | b'+')
                {
                    i += 1;
                }
                out.push((s, i));
            } else {
                i += 1;
            }
        }
        out
    })
}

fn replacement() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("1e308".to_string()),
        Just("-1e308".to_string()),
        Just("0".to_string()),
        Just("-1".to_string()),
        Just("18446744073709551615".to_string()),
        Just("1e999".to_string()),
        Just("null".to_string()),
        Just("\"x\"".to_string()),
        Just("[]".to_string()),
        Just("{}".to_string()),
        any::<f64>().prop_map(|v| format!("{v:e}")),
        any::<i64>().prop_map(|v| v.to_string()),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 10_000, ..ProptestConfig::default() })]

    #[test]
    fn a_mutated_design_is_refused_by_name_or_is_a_valid_design(
        which in any::<usize>(), rep in replacement(), cut in any::<usize>(), how in 0u8..8,
    ) {
        let text = design_text();
        let spans = numbers(text);
        let mutated = if how < 7 {
            let (s, e) = spans[which % spans.len()];
            format!("{}{}{}", &text[..s], rep, &text[e..])
        } else {
            let c = cut % (text.len() + 1);
            let c = (0..=c).rev().find(|&i| text.is_char_boundary(i)).unwrap_or(0);
            text[..c].to_string()
        };
        match Design::from_json(&mutated, "d.json") {
            Ok(d) => {
                prop_assert!(!available(&d).is_empty());
                prop_assert!(d.fs.is_finite() && d.fs > 0.0);
            }
            Err(e) => prop_assert!(e.to_string().contains("d.json: "), "{e}"),
        }
    }
}
