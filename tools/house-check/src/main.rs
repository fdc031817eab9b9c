//! `house-check`: Sismo's house rules measured on its own sources.
//!
//! It reads every `.rs` file under `crates/*/src` (in-file `#[cfg(test)]` modules
//! excluded) and prints four figures:
//!
//! 1. the binary crate's (`crates/sismo`) share of the non-test lines, at most 15 %;
//! 2. the binary crate's functions longer than 150 lines (none allowed);
//! 3. command modules (`crates/sismo/src/cmd/*.rs`) that import another command
//!    module (none allowed);
//! 4. module cycles in any crate: files that reach each other through `use` and
//!    inline paths, a re-export (`pub use`) followed to the file that defines the
//!    name (none allowed).
//!
//! `house-check [ROOT]` prints them; `--enforce` also exits 1 when a rule is broken.
//! A line counts whatever it holds (code, comment or blank), as `wc -l` counts it.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The largest share of the non-test lines the binary crate may hold.
const MAX_BINARY_SHARE: f64 = 0.15;
/// The longest function the binary crate may hold, lines.
const MAX_FN_LINES: usize = 150;
/// The binary crate's folder under `crates/`.
const BINARY: &str = "sismo";

fn main() {
    let mut root = PathBuf::from(".");
    let mut enforce = false;
    for a in std::env::args().skip(1) {
        match a.as_str() {
            "--enforce" => enforce = true,
            "-h" | "--help" => {
                println!("usage: house-check [--enforce] [ROOT]  (ROOT: the workspace, default .)");
                return;
            }
            other => root = PathBuf::from(other),
        }
    }
    match check(&root) {
        Ok(report) => {
            print!("{}", report.text);
            if enforce && !report.broken.is_empty() {
                eprintln!("house rules broken: {}", report.broken.join("; "));
                std::process::exit(1);
            }
        }
        Err(e) => {
            eprintln!("house-check: {e}");
            std::process::exit(2);
        }
    }
}

/// What the check found.
struct Report {
    text: String,
    broken: Vec<String>,
}

/// One source file, its code with comments and literals blanked.
struct SourceFile {
    crate_name: String,
    /// Module path inside its crate (`[]` for the crate root).
    module: Vec<String>,
    rel: String,
    code: String,
    /// Per line: inside a test module.
    test_line: Vec<bool>,
}

fn check(root: &Path) -> Result<Report, String> {
    let crates_dir = root.join("crates");
    let mut files = Vec::new();
    let mut crate_names: Vec<String> = std::fs::read_dir(&crates_dir)
        .map_err(|e| format!("cannot read {}: {e}", crates_dir.display()))?
        .filter_map(|e| e.ok())
        .filter(|e| e.path().join("src").is_dir())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    crate_names.sort();
    for c in &crate_names {
        let src = crates_dir.join(c).join("src");
        let mut paths = Vec::new();
        walk(&src, &mut paths)?;
        paths.sort();
        for p in paths {
            let text = std::fs::read_to_string(&p)
                .map_err(|e| format!("cannot read {}: {e}", p.display()))?;
            let rel_src = p.strip_prefix(&src).unwrap_or(&p);
            let module = module_path(rel_src);
            let code = blank(&text);
            let test_line = test_lines(&code);
            files.push(SourceFile {
                crate_name: c.clone(),
                module,
                rel: format!("crates/{c}/src/{}", rel_src.display()),
                code,
                test_line,
            });
        }
    }
    let test_files = test_only_files(&files);
    files.retain(|f| !test_files.contains(&(f.crate_name.clone(), f.module.clone())));

    let mut text = String::new();
    let mut broken = Vec::new();

    // 1. Line shares.
    let mut per_crate: BTreeMap<&str, usize> = BTreeMap::new();
    for f in &files {
        *per_crate.entry(&f.crate_name).or_default() += f.test_line.iter().filter(|t| !**t).count();
    }
    let total: usize = per_crate.values().sum();
    text.push_str("non-test lines of crates/*/src:\n");
    for (c, n) in &per_crate {
        text.push_str(&format!(
            "  {c:<12} {n:>6}  {:5.1} %\n",
            100.0 * *n as f64 / total.max(1) as f64
        ));
    }
    text.push_str(&format!("  {:<12} {total:>6}\n", "total"));
    let share = per_crate.get(BINARY).copied().unwrap_or(0) as f64 / total.max(1) as f64;
    text.push_str(&format!(
        "binary crate share: {:.1} % (at most {:.0} %)\n",
        100.0 * share,
        100.0 * MAX_BINARY_SHARE
    ));
    if share > MAX_BINARY_SHARE {
        broken.push(format!(
            "the binary crate holds {:.1} % of the lines",
            100.0 * share
        ));
    }

    // 2. Long functions in the binary crate.
    let mut long = Vec::new();
    for f in files.iter().filter(|f| f.crate_name == BINARY) {
        for (name, line, len) in functions(&f.code) {
            if len > MAX_FN_LINES && !f.test_line[line] {
                long.push(format!("{}:{} {name} ({len} lines)", f.rel, line + 1));
            }
        }
    }
    text.push_str(&format!(
        "binary functions over {MAX_FN_LINES} lines: {}\n",
        long.len()
    ));
    for l in &long {
        text.push_str(&format!("  {l}\n"));
    }
    if !long.is_empty() {
        broken.push(format!(
            "{} binary functions over {MAX_FN_LINES} lines",
            long.len()
        ));
    }

    // 3 and 4. The module graph.
    let graph = module_graph(&files);
    let mut cross = Vec::new();
    for (from, tos) in &graph {
        if from.0 != BINARY || from.1.len() != 2 || from.1[0] != "cmd" {
            continue;
        }
        for to in tos {
            if to.0 == from.0 && to.1.len() >= 2 && to.1[0] == "cmd" && to.1[1] != from.1[1] {
                cross.push(format!("cmd::{} imports cmd::{}", from.1[1], to.1[1]));
            }
        }
    }
    text.push_str(&format!(
        "command modules importing another: {}\n",
        cross.len()
    ));
    for c in &cross {
        text.push_str(&format!("  {c}\n"));
    }
    if !cross.is_empty() {
        broken.push(format!("{} command-module imports", cross.len()));
    }
    if std::env::var_os("HOUSE_CHECK_EDGES").is_some() {
        for (from, tos) in &graph {
            for to in tos {
                text.push_str(&format!(
                    "edge {}::{} -> {}\n",
                    from.0,
                    from.1.join("::"),
                    to.1.join("::")
                ));
            }
        }
    }
    let cycles = cycles(&graph);
    text.push_str(&format!("module cycles: {}\n", cycles.len()));
    for c in &cycles {
        text.push_str(&format!("  {c}\n"));
    }
    if !cycles.is_empty() {
        broken.push(format!("{} module cycles", cycles.len()));
    }
    Ok(Report { text, broken })
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), String> {
    for e in std::fs::read_dir(dir).map_err(|e| format!("cannot read {}: {e}", dir.display()))? {
        let p = e.map_err(|e| e.to_string())?.path();
        if p.is_dir() {
            walk(&p, out)?;
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
    Ok(())
}

/// `a/b.rs` → `[a, b]`, `a/mod.rs` → `[a]`, `lib.rs` and `main.rs` → `[]`.
fn module_path(rel: &Path) -> Vec<String> {
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if let Some(last) = parts.pop() {
        let stem = last.trim_end_matches(".rs").to_string();
        let root_file = parts.is_empty() && (stem == "lib" || stem == "main");
        if stem != "mod" && !root_file {
            parts.push(stem);
        }
    }
    parts
}

/// The text with comments, string and char literals replaced by spaces (newlines
/// kept), so braces and paths can be read off it.
fn blank(text: &str) -> String {
    let c: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    let keep = |ch: char| if ch == '\n' { '\n' } else { ' ' };
    while i < c.len() {
        let ch = c[i];
        let next = c.get(i + 1).copied();
        if ch == '/' && next == Some('/') {
            while i < c.len() && c[i] != '\n' {
                out.push(' ');
                i += 1;
            }
        } else if ch == '/' && next == Some('*') {
            let mut depth = 0;
            while i < c.len() {
                if c[i] == '/' && c.get(i + 1) == Some(&'*') {
                    depth += 1;
                    out.push_str("  ");
                    i += 2;
                } else if c[i] == '*' && c.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    out.push_str("  ");
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    out.push(keep(c[i]));
                    i += 1;
                }
            }
        } else if (ch == 'r' || ch == 'b')
            && !c
                .get(i.wrapping_sub(1))
                .is_some_and(|p| p.is_alphanumeric() || *p == '_')
            && raw_string_start(&c, i).is_some()
        {
            let (hashes, body) = raw_string_start(&c, i).unwrap_or((0, i));
            for _ in i..body {
                out.push(' ');
            }
            i = body;
            while i < c.len() {
                if c[i] == '"' && (1..=hashes).all(|h| c.get(i + h) == Some(&'#')) {
                    for _ in 0..=hashes {
                        out.push(' ');
                    }
                    i += hashes + 1;
                    break;
                }
                out.push(keep(c[i]));
                i += 1;
            }
        } else if ch == '"' {
            out.push(' ');
            i += 1;
            while i < c.len() {
                if c[i] == '\\' {
                    out.push(' ');
                    if let Some(&n) = c.get(i + 1) {
                        out.push(keep(n));
                    }
                    i += 2;
                    continue;
                }
                let end = c[i] == '"';
                out.push(keep(c[i]));
                i += 1;
                if end {
                    break;
                }
            }
        } else if ch == '\'' {
            // A char literal ('x', '\n', '\u{..}') or a lifetime ('a).
            let len = if next == Some('\\') {
                (i + 2..c.len().min(i + 12))
                    .find(|&j| c[j] == '\'')
                    .map(|j| j - i + 1)
            } else if c.get(i + 2) == Some(&'\'') {
                Some(3)
            } else {
                None
            };
            match len {
                Some(n) => {
                    for _ in 0..n {
                        out.push(' ');
                    }
                    i += n;
                }
                None => {
                    out.push(ch);
                    i += 1;
                }
            }
        } else {
            out.push(ch);
            i += 1;
        }
    }
    out
}

/// At `i`, a raw string (`r"`, `r#"`, `br"`…): the number of hashes and where its
/// body starts.
fn raw_string_start(c: &[char], i: usize) -> Option<(usize, usize)> {
    let mut j = i;
    if c[j] == 'b' {
        j += 1;
    }
    if c.get(j) != Some(&'r') {
        return None;
    }
    j += 1;
    let mut hashes = 0;
    while c.get(j) == Some(&'#') {
        hashes += 1;
        j += 1;
    }
    (c.get(j) == Some(&'"')).then_some((hashes, j + 1))
}

/// Lines inside `#[cfg(test)] mod … { … }` blocks.
fn test_lines(code: &str) -> Vec<bool> {
    let lines = code.lines().count() + 1;
    let mut test = vec![false; lines];
    let bytes = code.as_bytes();
    let mut from = 0;
    while let Some(pos) = code[from..].find("#[cfg(test)]") {
        let start = from + pos;
        from = start + 1;
        // The item after the attribute (and any further attributes).
        let rest = &code[start + "#[cfg(test)]".len()..];
        let item = rest.trim_start();
        let item = skip_attributes(item);
        let is_mod = item.starts_with("mod ") || item.starts_with("pub mod ");
        if !is_mod {
            continue;
        }
        let item_at = code.len() - item.len();
        let Some(open_rel) = code[item_at..].find(['{', ';']) else {
            continue;
        };
        let open = item_at + open_rel;
        if bytes[open] == b';' {
            continue;
        }
        let close = matching_brace(bytes, open).unwrap_or(code.len() - 1);
        let (l0, l1) = (line_of(code, start), line_of(code, close));
        for t in test.iter_mut().take(l1 + 1).skip(l0) {
            *t = true;
        }
    }
    test.truncate(code.lines().count());
    test
}

fn skip_attributes(mut s: &str) -> &str {
    while s.starts_with("#[") {
        let b = s.as_bytes();
        let mut depth = 0;
        let mut end = s.len();
        for (k, ch) in b.iter().enumerate() {
            match ch {
                b'[' => depth += 1,
                b']' => {
                    depth -= 1;
                    if depth == 0 {
                        end = k + 1;
                        break;
                    }
                }
                _ => {}
            }
        }
        s = s[end..].trim_start();
    }
    s
}

fn matching_brace(b: &[u8], open: usize) -> Option<usize> {
    let mut depth = 0usize;
    for (k, ch) in b.iter().enumerate().skip(open) {
        match ch {
            b'{' => depth += 1,
            b'}' => {
                depth -= 1;
                if depth == 0 {
                    return Some(k);
                }
            }
            _ => {}
        }
    }
    None
}

fn line_of(code: &str, at: usize) -> usize {
    code[..at].bytes().filter(|&b| b == b'\n').count()
}

/// Files declared as `#[cfg(test)] mod name;`: test code in a file of its own.
fn test_only_files(files: &[SourceFile]) -> BTreeSet<(String, Vec<String>)> {
    let mut out = BTreeSet::new();
    for f in files {
        let mut from = 0;
        while let Some(pos) = f.code[from..].find("#[cfg(test)]") {
            let start = from + pos + "#[cfg(test)]".len();
            from = start;
            let item = skip_attributes(f.code[start..].trim_start());
            let item = item.strip_prefix("pub ").unwrap_or(item);
            if let Some(rest) = item.strip_prefix("mod ") {
                let name: String = rest.chars().take_while(|c| is_ident(*c)).collect();
                if rest[name.len()..].trim_start().starts_with(';') {
                    let mut m = f.module.clone();
                    m.push(name);
                    out.insert((f.crate_name.clone(), m));
                }
            }
        }
    }
    out
}

fn is_ident(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// Every `fn NAME … { … }`: its name, first line (0-based) and length in lines.
fn functions(code: &str) -> Vec<(String, usize, usize)> {
    let b = code.as_bytes();
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(pos) = code[from..].find("fn ") {
        let at = from + pos;
        from = at + 3;
        if at > 0 && is_ident(b[at - 1] as char) {
            continue;
        }
        let name: String = code[at + 3..]
            .trim_start()
            .chars()
            .take_while(|c| is_ident(*c))
            .collect();
        if name.is_empty() {
            continue;
        }
        // The body: the first `{` before any `;` (a declaration without body ends
        // at `;`), parentheses and angle brackets of the signature skipped.
        let mut depth = 0i32;
        let mut open = None;
        for (k, &ch) in b.iter().enumerate().skip(at) {
            match ch {
                b'(' | b'[' => depth += 1,
                b')' | b']' => depth -= 1,
                b';' if depth == 0 => break,
                b'{' if depth == 0 => {
                    open = Some(k);
                    break;
                }
                _ => {}
            }
        }
        let Some(open) = open else { continue };
        let Some(close) = matching_brace(b, open) else {
            continue;
        };
        let (l0, l1) = (line_of(code, at), line_of(code, close));
        out.push((name, l0, l1 - l0 + 1));
    }
    out
}

type Node = (String, Vec<String>);

/// Edges between files of one crate: a file uses an item another file defines.
fn module_graph(files: &[SourceFile]) -> BTreeMap<Node, BTreeSet<Node>> {
    let modules: BTreeSet<Node> = files
        .iter()
        .map(|f| (f.crate_name.clone(), f.module.clone()))
        .collect();
    // Re-exports: (crate, module) → name → the path it stands for.
    let mut reexports: BTreeMap<Node, BTreeMap<String, Vec<String>>> = BTreeMap::new();
    let mut children: BTreeMap<Node, BTreeSet<String>> = BTreeMap::new();
    let mut uses: Vec<(Node, Vec<String>, bool)> = Vec::new();
    for f in files {
        let node = (f.crate_name.clone(), f.module.clone());
        let code = non_test(&f.code, &f.test_line);
        for name in declared_modules(&code) {
            children.entry(node.clone()).or_default().insert(name);
        }
        for (stmt, public) in use_statements(&code) {
            for path in expand_use(&stmt) {
                uses.push((node.clone(), path, public));
            }
        }
        let own: Vec<String> = declared_modules(&code)
            .into_iter()
            .map(|m| format!("{m}::"))
            .collect();
        for path in inline_paths(&code, &own) {
            uses.push((node.clone(), path, false));
        }
    }
    for (node, path, public) in &uses {
        if *public && let Some(abs) = absolute(node, path, &children) {
            let name = path.last().cloned().unwrap_or_default();
            reexports.entry(node.clone()).or_default().insert(name, abs);
        }
    }
    let mut graph: BTreeMap<Node, BTreeSet<Node>> = BTreeMap::new();
    for (node, path, public) in &uses {
        if *public {
            continue;
        }
        let Some(abs) = absolute(node, path, &children) else {
            continue;
        };
        if let Some(target) = resolve(&node.0, &abs, &modules, &reexports, 0)
            && target != *node
        {
            graph.entry(node.clone()).or_default().insert(target);
        }
    }
    graph
}

/// The code with test lines blanked.
fn non_test(code: &str, test: &[bool]) -> String {
    code.lines()
        .enumerate()
        .map(|(i, l)| {
            if test.get(i).copied().unwrap_or(false) {
                ""
            } else {
                l
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn declared_modules(code: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in code.lines() {
        let t = line.trim_start();
        let t = t
            .strip_prefix("pub(crate) ")
            .or_else(|| t.strip_prefix("pub "))
            .unwrap_or(t);
        if let Some(rest) = t.strip_prefix("mod ") {
            let name: String = rest.chars().take_while(|c| is_ident(*c)).collect();
            if !name.is_empty() {
                out.push(name);
            }
        }
    }
    out
}

/// `use …;` statements: their path text (whitespace removed) and whether they
/// re-export.
fn use_statements(code: &str) -> Vec<(String, bool)> {
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(pos) = code[from..].find("use ") {
        let at = from + pos;
        from = at + 4;
        let before = code[..at].trim_end();
        if code[..at].ends_with(|c: char| is_ident(c)) {
            continue;
        }
        let Some(end) = code[at..].find(';') else {
            continue;
        };
        // Whitespace only around `as` matters (a rename); elsewhere it goes.
        let words: Vec<&str> = code[at + 4..at + end].split_whitespace().collect();
        let mut stmt = String::new();
        for w in &words {
            if *w == "as" {
                stmt.push_str(" as ");
            } else {
                stmt.push_str(w);
            }
        }
        let public = before.ends_with("pub") || before.ends_with("pub(crate)");
        out.push((stmt, public));
        from = at + end;
    }
    out
}

/// `a::{b::{c, d}, e}` → `[a,b,c] [a,b,d] [a,e]` (`as` renames and `self` dropped).
fn expand_use(stmt: &str) -> Vec<Vec<String>> {
    fn go(prefix: &[String], s: &str, out: &mut Vec<Vec<String>>) {
        if let Some(open) = s.find('{') {
            let head: Vec<String> = s[..open]
                .split("::")
                .filter(|p| !p.is_empty())
                .map(String::from)
                .collect();
            let inner = &s[open + 1..s.rfind('}').unwrap_or(s.len())];
            let mut p = prefix.to_vec();
            p.extend(head);
            let mut depth = 0;
            let mut start = 0;
            let chars: Vec<char> = inner.chars().collect();
            for (k, ch) in chars.iter().enumerate() {
                match ch {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        let part: String = chars[start..k].iter().collect();
                        go(&p, &part, out);
                        start = k + 1;
                    }
                    _ => {}
                }
            }
            let part: String = chars[start..].iter().collect();
            go(&p, &part, out);
        } else {
            let s = s.split(" as ").next().unwrap_or(s);
            let mut p = prefix.to_vec();
            p.extend(s.split("::").filter(|x| !x.is_empty()).map(String::from));
            if p.last().is_some_and(|l| l == "self" || l == "*") {
                p.pop();
            }
            if !p.is_empty() && !s.is_empty() {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    go(&[], stmt, &mut out);
    out
}

/// Paths written inline: `crate::a::b`, `super::x`, `self::y`, and `child::z`
/// for each of `children` (the file's own submodules, given as `child::`).
fn inline_paths(code: &str, children: &[String]) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let b = code.as_bytes();
    let kws = ["crate::", "super::", "self::"]
        .iter()
        .map(|s| s.to_string())
        .chain(children.iter().cloned());
    for kw in kws {
        let kw = kw.as_str();
        let mut from = 0;
        while let Some(pos) = code[from..].find(kw) {
            let at = from + pos;
            from = at + kw.len();
            if at > 0 && (is_ident(b[at - 1] as char) || b[at - 1] == b':') {
                continue;
            }
            // Skip paths inside use statements (counted there).
            let line_start = code[..at].rfind(['\n', ';', '{']).map_or(0, |p| p + 1);
            if code[line_start..at].trim_start().starts_with("use ")
                || code[line_start..at].contains(" use ")
            {
                continue;
            }
            let mut path = vec![kw.trim_end_matches("::").to_string()];
            let mut k = at + kw.len();
            loop {
                let seg: String = code[k..].chars().take_while(|c| is_ident(*c)).collect();
                if seg.is_empty() {
                    break;
                }
                k += seg.len();
                path.push(seg);
                if code[k..].starts_with("::") {
                    k += 2;
                } else {
                    break;
                }
            }
            out.push(path);
        }
    }
    out
}

/// A path as written in `node` → an absolute path inside the crate, or `None` for
/// another crate's.
fn absolute(
    node: &Node,
    path: &[String],
    children: &BTreeMap<Node, BTreeSet<String>>,
) -> Option<Vec<String>> {
    let first = path.first()?;
    let mut abs = match first.as_str() {
        "crate" => Vec::new(),
        "super" => {
            let mut m = node.1.clone();
            m.pop();
            let mut rest = &path[1..];
            while rest.first().is_some_and(|s| s == "super") {
                m.pop();
                rest = &rest[1..];
            }
            m.extend(rest.iter().cloned());
            return Some(m);
        }
        "self" => node.1.clone(),
        name if children.get(node).is_some_and(|c| c.contains(name)) => {
            let mut m = node.1.clone();
            m.push(name.to_string());
            m.extend(path[1..].iter().cloned());
            return Some(m);
        }
        _ => return None,
    };
    abs.extend(path[1..].iter().cloned());
    Some(abs)
}

/// The file that defines what `abs` names: the longest module prefix, a re-export
/// there followed.
fn resolve(
    krate: &str,
    abs: &[String],
    modules: &BTreeSet<Node>,
    reexports: &BTreeMap<Node, BTreeMap<String, Vec<String>>>,
    depth: usize,
) -> Option<Node> {
    for n in (0..=abs.len()).rev() {
        let node = (krate.to_string(), abs[..n].to_vec());
        if modules.contains(&node) {
            if depth < 8
                && let Some(name) = abs.get(n)
                && let Some(target) = reexports.get(&node).and_then(|r| r.get(name))
            {
                let mut t = target.clone();
                t.extend(abs[n + 1..].iter().cloned());
                if t != abs {
                    return resolve(krate, &t, modules, reexports, depth + 1);
                }
            }
            return Some(node);
        }
    }
    None
}

/// The strongly connected components of more than one file (Tarjan).
fn cycles(graph: &BTreeMap<Node, BTreeSet<Node>>) -> Vec<String> {
    let nodes: Vec<Node> = graph
        .keys()
        .cloned()
        .chain(graph.values().flatten().cloned())
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let index_of: BTreeMap<&Node, usize> = nodes.iter().enumerate().map(|(i, n)| (n, i)).collect();
    let adj: Vec<Vec<usize>> = nodes
        .iter()
        .map(|n| {
            graph
                .get(n)
                .map(|s| s.iter().map(|t| index_of[t]).collect())
                .unwrap_or_default()
        })
        .collect();
    struct T {
        index: Vec<Option<usize>>,
        low: Vec<usize>,
        on: Vec<bool>,
        stack: Vec<usize>,
        next: usize,
        out: Vec<Vec<usize>>,
    }
    fn visit(v: usize, adj: &[Vec<usize>], t: &mut T) {
        t.index[v] = Some(t.next);
        t.low[v] = t.next;
        t.next += 1;
        t.stack.push(v);
        t.on[v] = true;
        for &w in &adj[v] {
            match t.index[w] {
                None => {
                    visit(w, adj, t);
                    t.low[v] = t.low[v].min(t.low[w]);
                }
                Some(iw) if t.on[w] => t.low[v] = t.low[v].min(iw),
                _ => {}
            }
        }
        if Some(t.low[v]) == t.index[v] {
            let mut comp = Vec::new();
            while let Some(w) = t.stack.pop() {
                t.on[w] = false;
                comp.push(w);
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                t.out.push(comp);
            }
        }
    }
    let n = nodes.len();
    let mut t = T {
        index: vec![None; n],
        low: vec![0; n],
        on: vec![false; n],
        stack: Vec::new(),
        next: 0,
        out: Vec::new(),
    };
    for v in 0..n {
        if t.index[v].is_none() {
            visit(v, &adj, &mut t);
        }
    }
    let name = |i: usize| {
        let (c, m) = &nodes[i];
        if m.is_empty() {
            format!("{c}::<root>")
        } else {
            format!("{c}::{}", m.join("::"))
        }
    };
    t.out
        .into_iter()
        .map(|mut comp| {
            comp.sort();
            comp.into_iter().map(name).collect::<Vec<_>>().join(" ↔ ")
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn comments_and_literals_are_blanked_but_lines_kept() {
        let src = "fn a() { let s = \"}{\"; // }\n let c = '}'; /* { */ }\n";
        let b = blank(src);
        assert_eq!(b.lines().count(), src.lines().count());
        assert!(!b.contains("\"}") && !b.contains("'}'"));
        let f = functions(&b);
        assert_eq!(f, vec![("a".to_string(), 0, 2)]);
    }

    #[test]
    fn test_modules_are_not_counted() {
        let src = "fn a() {}\n#[cfg(test)]\nmod tests {\n fn t() {}\n}\nfn b() {}\n";
        let t = test_lines(&blank(src));
        assert_eq!(t, vec![false, true, true, true, true, false]);
    }

    #[test]
    fn use_groups_expand() {
        assert_eq!(
            expand_use("crate::dashboard::Dash as D"),
            vec![vec!["crate", "dashboard", "Dash"]]
        );
        let p = expand_use("crate::a::{b::{c,d},e,self}");
        assert_eq!(
            p,
            vec![
                vec!["crate", "a", "b", "c"],
                vec!["crate", "a", "b", "d"],
                vec!["crate", "a", "e"],
                vec!["crate", "a"],
            ]
        );
    }

    fn file(module: &[&str], code: &str) -> SourceFile {
        let code = blank(code);
        SourceFile {
            crate_name: "k".into(),
            module: module.iter().map(|s| s.to_string()).collect(),
            rel: String::new(),
            test_line: test_lines(&code),
            code,
        }
    }

    #[test]
    fn a_cycle_is_found_and_a_reexport_is_followed() {
        let files = vec![
            file(&[], "mod a;\nmod b;\npub use b::Thing;\n"),
            file(&["a"], "use crate::Thing;\npub fn f() {}\n"),
            file(&["b"], "pub struct Thing;\nfn g() { crate::a::f() }\n"),
        ];
        let g = module_graph(&files);
        let c = cycles(&g);
        assert_eq!(c, vec!["k::a ↔ k::b".to_string()]);
        // Without the back edge there is none.
        let files = vec![
            file(&[], "mod a;\nmod b;\npub use b::Thing;\n"),
            file(&["a"], "use crate::Thing;\npub fn f() {}\n"),
            file(&["b"], "pub struct Thing;\n"),
        ];
        assert!(cycles(&module_graph(&files)).is_empty());
    }

    #[test]
    fn a_command_importing_another_is_seen() {
        let files = vec![
            file(&["cmd"], "pub mod run;\npub mod design;\n"),
            file(&["cmd", "run"], "use super::design::load;\n"),
            file(&["cmd", "design"], "pub fn load() {}\n"),
        ];
        let g = module_graph(&files);
        let run = ("k".to_string(), vec!["cmd".to_string(), "run".to_string()]);
        assert!(g[&run].contains(&("k".to_string(), vec!["cmd".into(), "design".into()])));
    }
}
