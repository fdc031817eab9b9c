//! The JSON model file shared with scipy and MATLAB users.
//!
//! ```json
//! {"fs": 1000.0, "num": [...], "den": [...]}
//! ```
//!
//! `num` and `den` are in **descending powers of z** (what `scipy.signal.dlti(num,
//! den, dt=1/fs)` takes). Two optional integer keys shift the model:
//! `"delay": d` multiplies it by `z^-d` and `"preview": p` by `z^+p` (an inverse that
//! must be fed `p` samples ahead). Sismo writes identified models with any explicit
//! delay already folded into `num`/`den`, so scipy reads them unchanged. Other keys
//! (fit diagnostics, zeros and poles) are informative and ignored by readers.

use crate::tf::{Domain, Tf};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};

/// The highest model order a model file may have (a table model is order 6–12;
/// the fits and inverses are quadratic to cubic in it).
pub const MAX_MODEL_ORDER: usize = 100;
/// The largest `delay` or `preview` a model file may ask for, samples (10 s at
/// 1 kHz).
pub const MAX_MODEL_SHIFT: usize = 10_000;

/// The fields every model file has.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelFile {
    /// Sample rate in Hz.
    pub fs: f64,
    /// Numerator, descending powers of z.
    pub num: Vec<f64>,
    /// Denominator, descending powers of z.
    pub den: Vec<f64>,
    /// Extra pure delay in samples (z^-delay).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub delay: usize,
    /// Preview in samples (z^+preview): the model is fed that far ahead.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub preview: usize,
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

impl ModelFile {
    /// A file entry for a discrete transfer function.
    pub fn from_tf(tf: &Tf) -> Result<Self> {
        let fs = tf.domain.fs().ok_or_else(|| {
            Error::invalid("model", "only discrete models are written to model files")
        })?;
        Ok(ModelFile {
            fs,
            num: tf.num.clone(),
            den: tf.den.clone(),
            delay: 0,
            preview: 0,
        })
    }

    /// The transfer function `num/den`, validated (without the delay/preview shift,
    /// which the caller applies where it knows how: see [`ModelFile::shift`]).
    pub fn to_tf(&self) -> Result<Tf> {
        self.check_bounds()?;
        if self.num.is_empty() {
            return Err(Error::invalid(
                "num",
                "is empty: give at least one coefficient",
            ));
        }
        if self.den.is_empty() {
            return Err(Error::invalid(
                "den",
                "is empty: give at least one coefficient",
            ));
        }
        Tf::new(
            self.num.clone(),
            self.den.clone(),
            Domain::discrete(self.fs),
        )
    }

    /// Refuses sizes that no real model has before anything is sized by them: at
    /// most [`MAX_MODEL_ORDER`] coefficients in `num` and `den`, and `delay` and
    /// `preview` of at most [`MAX_MODEL_SHIFT`] samples.
    pub fn check_bounds(&self) -> Result<()> {
        for (name, len) in [("num", self.num.len()), ("den", self.den.len())] {
            if len > MAX_MODEL_ORDER + 1 {
                return Err(Error::invalid(
                    name,
                    format!(
                        "has {len} coefficients; at most {} (order {MAX_MODEL_ORDER}) are accepted",
                        MAX_MODEL_ORDER + 1
                    ),
                ));
            }
        }
        for (name, v) in [("delay", self.delay), ("preview", self.preview)] {
            if v > MAX_MODEL_SHIFT {
                return Err(Error::invalid(
                    name,
                    format!("is {v} samples; at most {MAX_MODEL_SHIFT} are accepted"),
                ));
            }
        }
        Ok(())
    }

    /// Net shift in samples: positive = preview (advance), negative = delay.
    pub fn shift(&self) -> isize {
        self.preview as isize - self.delay as isize
    }

    /// The model with a pure delay folded into the denominator (error if the file
    /// asks for preview, which no causal polynomial can represent).
    pub fn to_causal_tf(&self) -> Result<Tf> {
        self.check_bounds()?;
        if self.preview > self.delay {
            return Err(Error::invalid(
                "preview",
                "the model needs preview (future samples); it has no causal polynomial form",
            ));
        }
        let mut tf = self.to_tf()?;
        tf.den
            .extend(std::iter::repeat_n(0.0, self.delay - self.preview));
        Ok(tf)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delay_and_preview_keys_shift_the_model() {
        let m: ModelFile =
            serde_json::from_str(r#"{"fs": 100.0, "num": [0.5], "den": [1.0, -0.5], "delay": 2}"#)
                .unwrap();
        assert_eq!(m.shift(), -2);
        // z^-2 · 0.5/(z − 0.5) = 0.5/(z³ − 0.5 z²).
        let tf = m.to_causal_tf().unwrap();
        assert_eq!(tf.den, vec![1.0, -0.5, 0.0, 0.0]);
        let p: ModelFile =
            serde_json::from_str(r#"{"fs": 100.0, "num": [1.0], "den": [1.0], "preview": 3}"#)
                .unwrap();
        assert_eq!(p.shift(), 3);
        assert!(
            p.to_causal_tf()
                .unwrap_err()
                .to_string()
                .contains("preview")
        );
        // Written files round-trip, and the zero shifts are not written.
        let text = serde_json::to_string(&ModelFile::from_tf(&tf).unwrap()).unwrap();
        assert!(!text.contains("delay") && !text.contains("preview"));
        let back: ModelFile = serde_json::from_str(&text).unwrap();
        assert_eq!(back.to_tf().unwrap(), tf);
    }
}
