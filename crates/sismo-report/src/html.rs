//! The pieces of an HTML report a lab engineer forwards: a header of what was run
//! (date, version, command line, seeds, rig), tables with units, numbered figures
//! with captions, and links to every file the command wrote.

use sismo_core::plant::RigParams;
use std::path::Path;

/// One figure: its PNG (relative to the report; the SVG sits beside it), a title and
/// a caption that says what to see, with numbers.
#[derive(Debug, Clone)]
pub struct Figure {
    /// `figures/….png`, relative to the report.
    pub png: String,
    /// A short title.
    pub title: String,
    /// What the figure shows and what came out.
    pub caption: String,
}

/// Zeros as `re±imj` with three decimals, comma-separated; `none` when there are
/// none.
pub fn zeros_text(z: &[sismo_core::C64]) -> String {
    if z.is_empty() {
        return "none".into();
    }
    z.iter()
        .map(|z| format!("{:.3}{:+.3}j", z.re, z.im))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The samples `w0..w1` of one second (at `fs`) around the largest |r|, inside
/// the record.
pub fn peak_window(r: &[f64], fs: f64) -> (usize, usize) {
    let n = r.len();
    let peak = r
        .iter()
        .enumerate()
        .max_by(|x, y| x.1.abs().total_cmp(&y.1.abs()))
        .map(|(k, _)| k)
        .unwrap_or(0);
    let half = (fs as usize / 2).min(n / 2);
    let w0 = peak.saturating_sub(half).min(n.saturating_sub(2 * half));
    (w0, (w0 + 2 * half).min(n))
}

/// HTML-escapes text.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The style every report shares.
pub const STYLE: &str = "body{font:15px/1.45 'DejaVu Sans',Verdana,sans-serif;max-width:1060px;margin:1.2em auto;padding:0 1em;color:#1d2733}\
h1{font-size:1.5em;margin:.2em 0}h2{font-size:1.2em;margin:1.4em 0 .5em;border-bottom:1px solid #d8dee6}\
table{border-collapse:collapse;font-variant-numeric:tabular-nums}td,th{border:1px solid #c5ccd6;padding:2px 7px;text-align:right}\
th{background:#eef2f6}td.l,th.l{text-align:left}.meta td{text-align:left;border:0;padding:1px 10px 1px 0;vertical-align:top}\
.meta td:first-child{color:#5f6b7a;white-space:nowrap}code{font-size:.92em}figure{margin:1.2em 0}img{max-width:100%;border:1px solid #e3e7ec}\
figcaption{font-size:.93em;color:#333}.small{font-size:.88em;color:#444}ul.files{columns:2}.best{font-weight:bold}.headline{font-size:1.08em;background:#f3f6fa;border-left:4px solid #1565c0;padding:.5em .8em}";

/// The current time, UTC: year, month, day, hour, minute, second.
pub fn utc_fields() -> [i64; 6] {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (y, m, d) = civil_date(secs / 86_400);
    let rem = (secs % 86_400) as i64;
    [y, m, d, rem / 3600, (rem % 3600) / 60, rem % 60]
}

/// The current time, UTC, as `YYYY-MM-DD HH:MM:SS UTC`.
pub fn utc_now() -> String {
    let [y, m, d, hh, mm, ss] = utc_fields();
    format!("{y:04}-{m:02}-{d:02} {hh:02}:{mm:02}:{ss:02} UTC")
}

/// The civil date of a day count since 1970-01-01 (Howard Hinnant's algorithm).
pub fn civil_date(days: u64) -> (i64, i64, i64) {
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + if m <= 2 { 1 } else { 0 };
    (y, m, d)
}

/// The command line as typed (arguments with spaces or quotes are quoted).
pub fn command_line() -> String {
    std::env::args()
        .enumerate()
        .map(|(i, a)| {
            let a = if i == 0 { "sismo".to_string() } else { a };
            if a.is_empty() || a.chars().any(|c| " \t\"'$\\".contains(c)) {
                format!("'{}'", a.replace('\'', "'\\''"))
            } else {
                a
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// The rig in one line a reader can check: name, sample rate, moving mass,
/// cylinder, supply and the limits.
pub fn rig_summary(p: &RigParams, description: &str) -> String {
    let m = &p.mass;
    format!(
        "{description}: {:.0} Hz; moving mass {:.0} kg (platform {:.0}, payload {:.0}, rod {:.0}){}; \
         piston area {:.1} cm², half stroke {:.0} mm; supply {:.1} MPa; limits: stroke ±{:.0} mm, \
         velocity {:.2} m/s, acceleration {:.2} g",
        p.simulation.sample_rate_hz,
        m.platform_kg + m.payload_kg + m.rod_kg,
        m.platform_kg,
        m.payload_kg,
        m.rod_kg,
        if p.specimen.mass_kg > 0.0 {
            format!(
                "; specimen {:.0} kg at {:.1} Hz, ζ {:.2}",
                p.specimen.mass_kg, p.specimen.frequency_hz, p.specimen.damping_ratio
            )
        } else {
            String::new()
        },
        1e4 * p.piston_area(),
        1e3 * p.cylinder.half_stroke_m,
        1e-6 * p.hydraulics.supply_pa,
        1e3 * p.limits.stroke_m,
        p.limits.velocity_m_per_s,
        p.limits.accel_m_s2 / 9.80665,
    )
}

/// The header every report opens with: date, version and command line, then
/// `rows` (label, HTML value).
pub fn header(rows: &[(&str, String)]) -> String {
    let mut all = vec![
        ("date", esc(&utc_now())),
        (
            "Sismo",
            esc(&format!("version {}", env!("CARGO_PKG_VERSION"))),
        ),
        ("command", format!("<code>{}</code>", esc(&command_line()))),
    ];
    all.extend(rows.iter().cloned());
    meta_table(&all)
}

/// A whole report page: `body`, then the list of every file in `out`.
pub fn page(title: &str, body: &str, out: &Path) -> String {
    format!(
        "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{} — {}</title>\n\
         <style>{STYLE}</style></head>\n<body>\n{body}\n<h2 id=\"files\">Files</h2>\n{}\n</body></html>\n",
        esc(title),
        esc(&utc_now()),
        file_links(out, "report.html")
    )
}

/// A two-column table of labels and values (values are HTML already).
pub fn meta_table(rows: &[(&str, String)]) -> String {
    let body: String = rows
        .iter()
        .map(|(k, v)| format!("<tr><td>{}</td><td>{v}</td></tr>", esc(k)))
        .collect();
    format!("<table class=\"meta\">{body}</table>")
}

/// A table with a header row; `left` columns are left-aligned; cells are HTML.
pub fn table(head: &[&str], rows: &[Vec<String>], left: usize) -> String {
    let cls = |i: usize| if i < left { " class=\"l\"" } else { "" };
    let th: String = head
        .iter()
        .enumerate()
        .map(|(i, h)| format!("<th{}>{h}</th>", cls(i)))
        .collect();
    let body: String = rows
        .iter()
        .map(|r| {
            let tds: String = r
                .iter()
                .enumerate()
                .map(|(i, c)| format!("<td{}>{c}</td>", cls(i)))
                .collect();
            format!("<tr>{tds}</tr>\n")
        })
        .collect();
    format!("<table><tr>{th}</tr>\n{body}</table>")
}

/// Figures numbered from `first`, each with its caption and a link to its SVG.
pub fn figures(figs: &[Figure], first: usize) -> String {
    figs.iter()
        .enumerate()
        .map(|(i, f)| {
            format!(
                "<figure id=\"fig{n}\"><img src=\"{png}\" alt=\"Figure {n}: {t}\"><figcaption><b>Figure {n}. {t}.</b> {c} \
                 (<a href=\"{svg}\">SVG</a>)</figcaption></figure>\n",
                n = first + i,
                png = esc(&f.png),
                svg = esc(&f.png.replace(".png", ".svg")),
                t = esc(&f.title),
                c = esc(&f.caption),
            )
        })
        .collect()
}

/// Every file under `dir` (not the report itself), as links with sizes, grouped by
/// folder; the total size first.
pub fn file_links(dir: &Path, skip: &str) -> String {
    let mut files = Vec::new();
    collect(dir, dir, &mut files);
    files.sort();
    let total: u64 = files.iter().map(|(_, s)| s).sum();
    let items: String = files
        .iter()
        .filter(|(p, _)| p != skip)
        .map(|(p, s)| {
            format!(
                "<li><a href=\"{0}\">{0}</a> <span class=\"small\">({1})</span></li>",
                esc(p),
                size(*s)
            )
        })
        .collect();
    format!(
        "<p class=\"small\">{} files, {} in all.</p><ul class=\"small files\">{items}</ul>",
        files.len(),
        size(total)
    )
}

/// Files under `dir` and their total size, bytes.
pub fn folder_size(dir: &Path) -> (usize, u64) {
    let mut files = Vec::new();
    collect(dir, dir, &mut files);
    (files.len(), files.iter().map(|(_, s)| s).sum())
}

fn collect(root: &Path, dir: &Path, out: &mut Vec<(String, u64)>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        if p.is_dir() {
            collect(root, &p, out);
        } else if let Ok(m) = e.metadata() {
            let rel = p.strip_prefix(root).unwrap_or(&p).display().to_string();
            out.push((rel, m.len()));
        }
    }
}

/// A byte count for people: 812 B, 4.1 kB, 7.2 MB.
pub fn size(b: u64) -> String {
    let b = b as f64;
    if b < 1e3 {
        format!("{b:.0} B")
    } else if b < 1e6 {
        format!("{:.1} kB", b / 1e3)
    } else {
        format!("{:.1} MB", b / 1e6)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_dates_are_right_on_known_days() {
        assert_eq!(civil_date(0), (1970, 1, 1));
        assert_eq!(civil_date(11_016), (2000, 2, 29));
        assert_eq!(civil_date(20_802), (2026, 12, 15));
    }

    #[test]
    fn the_peak_window_is_one_second_around_the_peak_and_inside_the_record() {
        let mut r = vec![0.0; 5000];
        r[2500] = -3.0;
        assert_eq!(peak_window(&r, 1000.0), (2000, 3000));
        r[2500] = 0.0;
        r[100] = 2.0;
        assert_eq!(peak_window(&r, 1000.0), (0, 1000));
        r[4990] = 5.0;
        assert_eq!(peak_window(&r, 1000.0), (4000, 5000));
        assert_eq!(peak_window(&r[..600], 1000.0), (0, 600));
    }

    #[test]
    fn sizes_and_escapes_read_well() {
        assert_eq!(size(812), "812 B");
        assert_eq!(size(4_100), "4.1 kB");
        assert_eq!(size(7_200_000), "7.2 MB");
        assert_eq!(esc("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
    }
}
