//! Numeric columns of CSV files with a header row: one reader for every file
//! Sismo reads (records, test recordings, drives, FRFs), and the writer of its own.

use crate::LabError;
use sismo_core::C64;
use sismo_core::spectral::FrfEstimate;
use sismo_rt::offline::RunRecord;
use std::path::Path;

type Result<T> = std::result::Result<T, LabError>;

fn user(msg: String) -> LabError {
    LabError::Input(msg)
}

/// Named numeric columns read from a CSV file.
pub struct Columns {
    /// The columns asked for, in the order asked.
    pub data: Vec<Vec<f64>>,
}

/// The header row of `path` (a UTF-8 byte-order mark is dropped; lines may end
/// in LF, CRLF or CR; `#` starts a comment line), checked: not empty, no two
/// columns of the same name (which would make a column ambiguous), and not a row
/// of numbers (a file without a header would lose its first row and be read by
/// position). Returns the reader positioned after it.
fn open_csv(path: &Path) -> Result<(csv::Reader<std::io::Cursor<Vec<u8>>>, csv::StringRecord)> {
    let text =
        std::fs::read(path).map_err(|e| user(format!("cannot read {}: {e}", path.display())))?;
    csv_of(text, path)
}

/// [`open_csv`] on the bytes of `path`.
fn csv_of(
    mut text: Vec<u8>,
    path: &Path,
) -> Result<(csv::Reader<std::io::Cursor<Vec<u8>>>, csv::StringRecord)> {
    if text.starts_with(&[0xEF, 0xBB, 0xBF]) {
        text.drain(..3);
    }
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(std::io::Cursor::new(text));
    let headers = rdr
        .headers()
        .map_err(|e| {
            user(format!(
                "{}: cannot read the header row: {e}",
                path.display()
            ))
        })?
        .clone();
    if headers.is_empty() || headers.iter().all(|h| h.is_empty()) {
        return Err(user(format!(
            "{}: the file is empty or has no header row; the first line must name the columns",
            path.display()
        )));
    }
    if headers.iter().all(|h| h.parse::<f64>().is_ok()) {
        return Err(user(format!(
            "{}: the first line is numbers ({}), not column names; add a header row naming the columns (for example time_s,accel_g)",
            path.display(),
            headers.iter().collect::<Vec<_>>().join(",")
        )));
    }
    for (i, h) in headers.iter().enumerate() {
        if headers.iter().skip(i + 1).any(|o| o == h) {
            return Err(user(format!(
                "{}: two columns are named '{h}'; name every column once so that none is read for another",
                path.display()
            )));
        }
    }
    Ok((rdr, headers))
}

/// The column names of `path`'s header row (checked as [`read_columns`] does).
pub fn read_header(path: &Path) -> Result<Vec<String>> {
    Ok(open_csv(path)?.1.iter().map(str::to_string).collect())
}

/// Reads the named columns of `path`. Every cell of those columns must be a finite
/// number; the error names the file, the line and the column otherwise. One reader
/// for every command: see [`open_csv`] for what the header must be.
pub fn read_columns(path: &Path, names: &[&str]) -> Result<Columns> {
    let text =
        std::fs::read(path).map_err(|e| user(format!("cannot read {}: {e}", path.display())))?;
    columns_of(text, path, names)
}

/// [`read_columns`] on the bytes of `path`.
fn columns_of(text: Vec<u8>, path: &Path, names: &[&str]) -> Result<Columns> {
    let (mut rdr, headers) = csv_of(text, path)?;
    let mut idx = Vec::with_capacity(names.len());
    for name in names {
        match headers.iter().position(|h| h == *name) {
            Some(i) => idx.push(i),
            None => {
                let avail: Vec<&str> = headers.iter().collect();
                return Err(user(format!(
                    "{}: no column named '{name}'; the header has {}",
                    path.display(),
                    avail
                        .iter()
                        .map(|s| format!("'{s}'"))
                        .collect::<Vec<_>>()
                        .join(", ")
                )));
            }
        }
    }
    let mut data = vec![Vec::new(); names.len()];
    for rec in rdr.records() {
        let rec = rec.map_err(|e| user(format!("{}: {e}", path.display())))?;
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        for (c, &i) in idx.iter().enumerate() {
            let cell = rec.get(i).ok_or_else(|| {
                user(format!(
                    "{}: line {line} has no value for column '{}'",
                    path.display(),
                    names[c]
                ))
            })?;
            let v: f64 = cell.parse().map_err(|_| {
                user(format!(
                    "{}: line {line}, column '{}': '{cell}' is not a number",
                    path.display(),
                    names[c]
                ))
            })?;
            if !v.is_finite() {
                return Err(user(format!(
                    "{}: line {line}, column '{}': {cell} is not a finite number; \
                     remove or repair the sample (NaN and infinity cannot be analysed)",
                    path.display(),
                    names[c]
                )));
            }
            data[c].push(v);
        }
    }
    if data.first().is_none_or(|d| d.is_empty()) {
        return Err(user(format!(
            "{}: the file has a header but no data rows",
            path.display()
        )));
    }
    Ok(Columns { data })
}

/// Appends `v` exactly as Rust's `format!("{v:e}")` writes it — the shortest
/// digits that read back to the same `f64`, the closest of them to `v`, as
/// `d.ddde-x` (`1e0`, `-2.5e-7`, `0e0`, `NaN`, `inf`) — without the formatting
/// machinery. The digits are Ryu's (shortest and closest too); where two
/// shortest candidates are exactly as close, Ryu keeps the even one and Rust the
/// one of larger magnitude, so an exact tie is found and rounded Rust's way. The
/// CSVs Sismo writes stay byte for byte what they were (a test compares millions
/// of numbers with `format!`).
pub fn push_exp(out: &mut Vec<u8>, v: f64, buf: &mut ryu::Buffer) {
    if v.is_nan() {
        out.extend_from_slice(b"NaN");
        return;
    }
    if v.is_infinite() {
        out.extend_from_slice(if v > 0.0 { b"inf" } else { b"-inf" });
        return;
    }
    if v == 0.0 {
        out.extend_from_slice(if v.is_sign_negative() {
            b"-0e0"
        } else {
            b"0e0"
        });
        return;
    }
    let s = buf.format_finite(v.abs()).as_bytes();
    // Ryu writes a positive number in one of five shapes: `d`, `d.ddd` or
    // `ddd.ddd` (digits on both sides of the point), `ddd00.0` (an integer),
    // `0.000ddd`, each possibly followed by `e±x`. Its digits never end in a zero
    // except an integer's, so only those need trimming.
    // An exponent is at most `e-324`: its `e` is among the last five bytes.
    let tail = s.len().saturating_sub(5);
    let (mantissa, exp10): (&[u8], i32) = match s[tail..].iter().rposition(|&c| c == b'e') {
        Some(k) => (&s[..tail + k], parse_i32(&s[tail + k + 1..])),
        None => (s, 0),
    };
    // The significant digits, and the decimal exponent of the first.
    let mut sig = [0u8; 24];
    let n: usize;
    let point: i32;
    if mantissa.len() > 1 && mantissa[0] == b'0' {
        let frac = &mantissa[2..];
        let zeros = frac.iter().take_while(|&&c| c == b'0').count();
        let digits = &frac[zeros..];
        n = digits.len().min(sig.len());
        sig[..n].copy_from_slice(&digits[..n]);
        point = -(zeros as i32);
    } else {
        let (int, frac) = match mantissa.iter().position(|&c| c == b'.') {
            Some(p) => (&mantissa[..p], &mantissa[p + 1..]),
            None => (mantissa, &mantissa[mantissa.len()..]),
        };
        point = int.len() as i32;
        if frac == b"0" {
            // An integer: its zeros are not significant.
            let mut ni = int.len().min(sig.len());
            while ni > 1 && int[ni - 1] == b'0' {
                ni -= 1;
            }
            sig[..ni].copy_from_slice(&int[..ni]);
            n = ni;
        } else {
            let ni = int.len().min(sig.len());
            sig[..ni].copy_from_slice(&int[..ni]);
            let nf = frac.len().min(sig.len() - ni);
            sig[ni..ni + nf].copy_from_slice(&frac[..nf]);
            n = ni + nf;
        }
    }
    let e = point - 1 + exp10;
    // A tie needs two shortest candidates within one ulp: 16 digits or more
    // (10^-n < 2^-52), or a subnormal, whose ulp is wider than its digits.
    if (n >= 16 || v.abs() < f64::MIN_POSITIVE)
        && (sig[n - 1] - b'0').is_multiple_of(2)
        && is_tie_above(v.abs(), &sig[..n], e)
    {
        sig[n - 1] += 1;
    }
    if v < 0.0 {
        out.push(b'-');
    }
    out.push(sig[0]);
    if n > 1 {
        out.push(b'.');
        out.extend_from_slice(&sig[1..n]);
    }
    out.push(b'e');
    let mut itoa = [0u8; 12];
    let mut k = itoa.len();
    let mut m = e.unsigned_abs();
    loop {
        k -= 1;
        itoa[k] = b'0' + (m % 10) as u8;
        m /= 10;
        if m == 0 {
            break;
        }
    }
    if e < 0 {
        out.push(b'-');
    }
    out.extend_from_slice(&itoa[k..]);
}

/// True when `a` (finite, positive) is exactly the digits `d` (first digit at
/// decimal exponent `e`) followed by a 5: the midpoint between `d` and the next
/// candidate up.
fn is_tie_above(a: f64, d: &[u8], e: i32) -> bool {
    // X = d·10 + 5, an integer of at most 18 digits; a == X · 10^q.
    let q = e - d.len() as i32;
    // With q < 0, a = X / 10^p (p = −q) needs a · 2^p to be an integer: the
    // lowest set bit of a must sit at 2^−p or above. Most numbers fail this
    // at once (a 17-digit 1e-3 has bits down to 2^−62).
    if q < 0 {
        let bits = a.to_bits();
        let biased = ((bits >> 52) & 0x7ff) as i32;
        let frac = bits & ((1u64 << 52) - 1);
        let (m, exp2) = if biased == 0 {
            (frac, -1074)
        } else {
            (frac | (1u64 << 52), biased - 1075)
        };
        if m == 0 || exp2 + m.trailing_zeros() as i32 + (-q) < 0 {
            return false;
        }
    }
    let x = d
        .iter()
        .fold(0u64, |acc, &c| acc * 10 + u64::from(c - b'0'))
        * 10
        + 5;
    if q >= 0 {
        // An integer: at most 2^53 times a power of two, so 5^q ≤ 2^53 (q ≤ 22).
        if q > 22 || a >= 1.0e38 {
            return false;
        }
        let Some(t) = (x as u128).checked_mul(10u128.pow(q as u32)) else {
            return false;
        };
        a.fract() == 0.0 && a as u128 == t
    } else {
        // a = X / (2^p 5^p): 5^p must divide X (X ≤ 10^18, so p ≤ 25), and then
        // a · 2^p (exact: a scaling by a power of two) must be the integer X / 5^p.
        let p = (-q) as u32;
        if p > 25 {
            return false;
        }
        let five = 5u64.pow(p);
        if x % five != 0 {
            return false;
        }
        let y = x / five;
        let scaled = a * 2f64.powi(p as i32);
        scaled.is_finite() && scaled.fract() == 0.0 && scaled < 1.8e19 && scaled as u64 == y
    }
}

/// A small signed decimal (Ryu's exponent).
fn parse_i32(s: &[u8]) -> i32 {
    let (neg, digits) = match s.split_first() {
        Some((b'-', rest)) => (true, rest),
        _ => (false, s),
    };
    let m = digits
        .iter()
        .fold(0i32, |a, &c| a * 10 + i32::from(c - b'0'));
    if neg { -m } else { m }
}

/// Writes rows of numbers with a header, creating parent folders.
pub fn write_csv(path: &Path, header: &[&str], rows: impl Iterator<Item = Vec<f64>>) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| user(format!("cannot create folder {}: {e}", dir.display())))?;
    }
    let failed =
        |e: &dyn std::fmt::Display| LabError::Io(format!("writing {}: {e}", path.display()));
    // The header through the CSV writer (it quotes a name that needs it); the rows,
    // numbers that never need quoting, formatted straight into one buffer.
    let mut w = csv::Writer::from_path(path)
        .map_err(|e| user(format!("cannot write {}: {e}", path.display())))?;
    w.write_record(header).map_err(|e| failed(&e))?;
    let file = w.into_inner().map_err(|e| failed(&e))?;
    let mut out = std::io::BufWriter::with_capacity(1 << 20, file);
    use std::io::Write as _;
    let mut line: Vec<u8> = Vec::with_capacity(512);
    let mut digits = ryu::Buffer::new();
    for r in rows {
        line.clear();
        for (i, v) in r.iter().enumerate() {
            if i > 0 {
                line.push(b',');
            }
            push_exp(&mut line, *v, &mut digits);
        }
        line.push(b'\n');
        out.write_all(&line).map_err(|e| failed(&e))?;
    }
    out.flush().map_err(|e| failed(&e))?;
    Ok(())
}

fn db(h: C64) -> f64 {
    20.0 * h.norm().max(1e-300).log10()
}

/// Writes the FRF estimate (and, if given, a model's response at the same bins).
pub fn write_frf_csv(path: &Path, est: &FrfEstimate, model: Option<&[C64]>) -> Result<()> {
    let mut header = vec![
        "freq_hz",
        "h1_re",
        "h1_im",
        "h1_mag_db",
        "h1_phase_deg",
        "h2_re",
        "h2_im",
        "coherence",
        "h1_random_error",
    ];
    if model.is_some() {
        header.extend(["model_re", "model_im", "model_mag_db", "model_phase_deg"]);
    }
    let err = est.random_error();
    let rows = (0..est.freqs.len()).map(|k| {
        let h = est.h1[k];
        let mut r = vec![
            est.freqs[k],
            h.re,
            h.im,
            db(h),
            h.arg().to_degrees(),
            est.h2[k].re,
            est.h2[k].im,
            est.coherence[k],
            err[k],
        ];
        if let Some(m) = model {
            r.extend([m[k].re, m[k].im, db(m[k]), m[k].arg().to_degrees()]);
        }
        r
    });
    write_csv(path, &header, rows)
}

/// Writes a run's record as Sismo's run CSV (one row per tick: time, the
/// references, the measured and true motion, the command, the spool and the
/// chamber pressures; SI units, named in each column).
pub fn write_run_csv(path: &Path, rec: &RunRecord) -> Result<()> {
    write_csv(
        path,
        &[
            "time_s",
            "reference_m_s2",
            "shaped_reference_m_s2",
            "accel_measured_m_s2",
            "accel_table_m_s2",
            "disp_measured_m",
            "disp_table_m",
            "vel_table_m_per_s",
            "disp_reference_m",
            "valve_command",
            "spool",
            "pressure_a_pa",
            "pressure_b_pa",
        ],
        (0..rec.t.len()).map(|k| {
            vec![
                rec.t[k],
                rec.reference[k],
                rec.shaped[k],
                rec.accel[k],
                rec.table_accel[k],
                rec.disp[k],
                rec.table_disp[k],
                rec.table_vel[k],
                rec.x_ref[k],
                rec.command[k],
                rec.spool[k],
                rec.pa[k],
                rec.pb[k],
            ]
        }),
    )
}

/// The bins of an FRF CSV (as [`write_frf_csv`] writes it: `freq_hz`, `h1_re`,
/// `h1_im`, `coherence`) above 0 Hz whose coherence is at least
/// `min_coherence`: frequencies (Hz) and H1. Refuses a file that reaches past
/// `nyquist_hz` (sampled at another rate) or keeps no bin.
pub fn read_coherent_frf(
    path: &Path,
    nyquist_hz: f64,
    min_coherence: f64,
) -> Result<(Vec<f64>, Vec<C64>)> {
    let c = read_columns(path, &["freq_hz", "h1_re", "h1_im", "coherence"])?;
    if let Some(f) = c.data[0].iter().find(|f| **f > nyquist_hz * (1.0 + 1e-9)) {
        return Err(user(format!(
            "{}: the FRF reaches {f} Hz but the model's Nyquist frequency is {nyquist_hz} Hz \
             (fs {} Hz): the two were sampled at different rates",
            path.display(),
            2.0 * nyquist_hz
        )));
    }
    let mut f = Vec::new();
    let mut h = Vec::new();
    for k in 0..c.data[0].len() {
        if c.data[0][k] > 0.0 && c.data[3][k] >= min_coherence {
            f.push(c.data[0][k]);
            h.push(C64::new(c.data[1][k], c.data[2][k]));
        }
    }
    if f.is_empty() {
        return Err(user(format!(
            "{}: no bin has coherence ≥ {min_coherence}; the FRF cannot bound the model error",
            path.display()
        )));
    }
    Ok((f, h))
}

#[cfg(test)]
mod exp_format {
    use super::push_exp;

    fn ours(v: f64) -> String {
        let mut out = Vec::new();
        push_exp(&mut out, v, &mut ryu::Buffer::new());
        String::from_utf8(out).unwrap()
    }

    #[test]
    fn numbers_are_written_as_rust_writes_them_with_e() {
        let mut special = vec![
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.1,
            0.5,
            2.5,
            1e-300,
            5e-324,
            -5e-324,
            f64::MIN_POSITIVE,
            f64::MAX,
            f64::MIN,
            f64::EPSILON,
            123456789.0,
            1e16,
            1e15,
            1.5e-5,
            0.001,
            9.80665,
            1690060720831323.3,
            9007199254740993.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        // Decimal-looking values of every magnitude, as records and runs hold, and
        // exact ties: large integers whose last digit is a 5 past the precision.
        for e in -30..30 {
            for m in [1.0, 2.5, 3.3333333333333335, 7.0, 9.99] {
                special.push(m * 10f64.powi(e));
            }
        }
        for k in 0..20_000u64 {
            special.push((1u64 << 54) as f64 + (4 * k) as f64);
            special.push(((1u64 << 53) + 2 * k + 1) as f64);
            special.push(k as f64 / 1024.0);
            special.push(-(k as f64) * 0.001);
        }
        for v in special {
            assert_eq!(ours(v), format!("{v:e}"), "{v:?}");
        }
        // Random bit patterns, and values in the twin's ranges.
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        for k in 0..3_000_000u64 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = match k % 3 {
                0 => f64::from_bits(x),
                1 => (x >> 11) as f64 / (1u64 << 53) as f64 * 2e7 - 1e7,
                _ => ((x >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 1e-3,
            };
            assert_eq!(ours(v), format!("{v:e}"), "{v:?} (bits {:#x})", v.to_bits());
        }
    }
}

#[cfg(test)]
mod fuzz {
    //! The CSV reader on arbitrary bytes and on mutated records (10,000 cases
    //! each): never a panic; a refusal names the file; what is read is finite and
    //! has the columns asked for.

    use super::*;
    use proptest::prelude::*;

    fn check(text: Vec<u8>) -> std::result::Result<(), TestCaseError> {
        let path = Path::new("rec.csv");
        match columns_of(text, path, &["time_s", "accel_g"]) {
            Ok(c) => {
                prop_assert_eq!(c.data.len(), 2);
                prop_assert_eq!(c.data[0].len(), c.data[1].len());
                prop_assert!(c.data.iter().flatten().all(|v| v.is_finite()));
            }
            Err(e) => prop_assert!(e.to_string().contains("rec.csv"), "{e}"),
        }
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 10_000, ..ProptestConfig::default() })]

        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
            check(bytes)?;
        }

        #[test]
        fn mutated_records_are_refused_by_name_or_read_finite(
            rows in proptest::collection::vec((-1e3f64..1e3, -2.0f64..2.0), 1..20),
            cell in any::<usize>(),
            rep in prop_oneof![Just("NaN"), Just("inf"), Just(""), Just("1e999"), Just("x"), Just("1,2"), Just("\"")],
            sep in prop_oneof![Just("\n"), Just("\r\n"), Just("\r")],
            bom in any::<bool>(),
            header in prop_oneof![Just("time_s,accel_g"), Just("time_s,time_s"), Just("1,2"), Just("accel_g"), Just("")],
        ) {
            let mut cells: Vec<String> = rows.iter().flat_map(|(t, a)| [t.to_string(), a.to_string()]).collect();
            let i = cell % cells.len();
            if cell % 4 == 0 {
                cells[i] = rep.to_string();
            }
            let body: Vec<String> = cells.chunks(2).map(|c| c.join(",")).collect();
            let mut text = String::new();
            if bom {
                text.push('\u{feff}');
            }
            text.push_str(header);
            text.push_str(sep);
            text.push_str(&body.join(sep));
            check(text.into_bytes())?;
        }
    }
}
