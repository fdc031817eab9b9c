//! PEER NGA `.AT2` accelerograms.
//!
//! Four header lines (title; event, date, station, component; units; `NPTS=  n,
//! DT=  dt SEC` or the older `n  dt  NPTS, DT`), then the values in g, several per
//! line. LF or CRLF line endings.

use crate::{Error, Result};

/// A ground-motion record.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// Title and event lines of the header.
    pub title: String,
    /// Event, station and component (header line 2).
    pub event: String,
    /// Sample interval, s.
    pub dt: f64,
    /// Accelerations in g.
    pub values_g: Vec<f64>,
}

fn bad(line: usize, what: String) -> Error {
    Error::invalid("AT2", format!("line {line}: {what}"))
}

/// The most samples a record may hold (an hour at 2.8 kHz; 80 MB of f64): a
/// header asking for more is refused before anything is allocated.
pub const MAX_RECORD_SAMPLES: usize = 10_000_000;

/// Parses the fourth header line, either `NPTS= n, DT= dt SEC` or `n dt NPTS, DT`.
fn parse_npts_dt(line: &str, lineno: usize) -> Result<(usize, f64)> {
    let up = line.to_ascii_uppercase();
    if up.contains("NPTS=") || up.contains("NPTS =") {
        let grab = |key: &str| -> Option<&str> {
            let i = up.find(key)?;
            let rest = &line[i + key.len()..];
            let rest = rest.trim_start_matches([' ', '=']);
            let end = rest
                .find(|c: char| {
                    !(c.is_ascii_digit()
                        || c == '.'
                        || c == '-'
                        || c == '+'
                        || c == 'E'
                        || c == 'e')
                })
                .unwrap_or(rest.len());
            Some(&rest[..end])
        };
        let n = grab("NPTS").and_then(|s| s.parse::<usize>().ok());
        let dt = grab("DT").and_then(|s| s.parse::<f64>().ok());
        match (n, dt) {
            (Some(n), Some(dt)) => Ok((n, dt)),
            _ => Err(bad(
                lineno,
                format!("cannot read NPTS and DT from '{}'", line.trim()),
            )),
        }
    } else {
        let toks: Vec<&str> = line.split_whitespace().collect();
        if toks.len() >= 2
            && let (Ok(n), Ok(dt)) = (toks[0].parse::<usize>(), toks[1].parse::<f64>())
        {
            return Ok((n, dt));
        }
        Err(bad(
            lineno,
            format!(
                "expected 'NPTS= n, DT= dt SEC' or 'n dt NPTS, DT', found '{}'",
                line.trim()
            ),
        ))
    }
}

/// Parses the text of an AT2 file.
///
/// ```
/// let text = "PEER\r\nEv\r\nUNITS OF G\r\nNPTS=  3, DT= .0100 SEC\r\n .1E-01 -.2E-01\r\n .3E-01\r\n";
/// let r = sismo_core::signal::parse_at2(text).unwrap();
/// assert_eq!(r.values_g, vec![0.01, -0.02, 0.03]);
/// assert_eq!(r.dt, 0.01);
/// ```
pub fn parse_at2(text: &str) -> Result<Record> {
    let lines: Vec<&str> = text.lines().map(|l| l.trim_end_matches('\r')).collect();
    if lines.len() < 4 {
        return Err(Error::invalid(
            "AT2",
            format!(
                "the header needs 4 lines (title, event, units, NPTS/DT) but the file has {}",
                lines.len()
            ),
        ));
    }
    let units = lines[2].to_ascii_uppercase();
    if !units.contains('G') {
        return Err(bad(
            3,
            format!(
                "expected acceleration in units of g, found '{}'",
                lines[2].trim()
            ),
        ));
    }
    let (n, dt) = parse_npts_dt(lines[3], 4)?;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(bad(
            4,
            format!("DT must be a positive number of seconds, got {dt}"),
        ));
    }
    if n == 0 {
        return Err(bad(4, "NPTS is 0: the record is empty".into()));
    }
    if n > MAX_RECORD_SAMPLES {
        return Err(bad(
            4,
            format!("NPTS = {n} is beyond the {MAX_RECORD_SAMPLES} samples a record may hold"),
        ));
    }
    // Sized by what the file holds, never by what its header claims.
    let mut values = Vec::with_capacity(n.min(text.len() / 2 + 1));
    for (i, l) in lines.iter().enumerate().skip(4) {
        for tok in l.split_whitespace() {
            let v: f64 = tok
                .parse()
                .map_err(|_| bad(i + 1, format!("'{tok}' is not a number")))?;
            if !v.is_finite() {
                return Err(bad(i + 1, format!("'{tok}' is not a finite number")));
            }
            values.push(v);
        }
    }
    if values.len() != n {
        return Err(Error::invalid(
            "AT2",
            format!(
                "the header says NPTS = {n} but the file holds {} values",
                values.len()
            ),
        ));
    }
    Ok(Record {
        title: lines[0].trim().to_string(),
        event: lines[1].trim().to_string(),
        dt,
        values_g: values,
    })
}
