//! The command line's part of a run the limits refuse: the motion each controller
//! commands is checked before the table moves, a refusal exits 2 naming the limit
//! and leaves no recording behind. (Precision's accuracy itself is a library test:
//! crates/sismo-lab/tests/accuracy.rs.)

mod common;
use common::*;

#[test]
fn a_reference_the_commanded_motion_cannot_fit_is_refused_before_the_run() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    design_on_twin(d, "40", "d.json");
    // A 0.3 Hz sine fits through the TVC's own generator (which cuts it to about a
    // third) but not once precision restores its displacement.
    let slow = |c: &str| {
        sismo(
            &[
                "run",
                "--design",
                "d.json",
                "--controller",
                c,
                "--reference",
                "sine",
                "--frequency",
                "0.3",
                "--peak",
                "0.051",
                "--duration",
                "20",
                "--out",
                &format!("slow-{c}"),
            ],
            d,
        )
    };
    let o = slow("precision");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("stroke limit"), "{}", stderr(&o));
    assert!(!d.join("slow-precision/run.csv").exists());
    ok(&slow("ffinv"), "ffinv on the slow sine");
}
