//! Reading numeric columns from a CSV file with a header row.

use crate::user;
use anyhow::{Context, Result};
use std::path::Path;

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
    let mut text =
        std::fs::read(path).map_err(|e| user(format!("cannot read {}: {e}", path.display())))?;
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
    let (mut rdr, headers) = open_csv(path)?;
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

/// Writes rows of numbers with a header, creating parent folders.
pub fn write_csv(path: &Path, header: &[&str], rows: impl Iterator<Item = Vec<f64>>) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| user(format!("cannot create folder {}: {e}", dir.display())))?;
    }
    let mut w = csv::Writer::from_path(path)
        .map_err(|e| user(format!("cannot write {}: {e}", path.display())))?;
    w.write_record(header)?;
    for r in rows {
        w.write_record(r.iter().map(|v| format!("{v:e}")))?;
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
