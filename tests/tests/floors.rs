//! core's floors: every module of `piezolab-core` imports only from the
//! floors below its own.
//!
//! The map is the table at the top of `core/src/lib.rs` (one place: the
//! crate's doc a newcomer reads is what this test holds). The test reads
//! every `crate::` path of core's sources outside `#[cfg(test)]` items
//! (a `use` line, a grouped `use crate::{a, b}` or a path in an
//! expression, comments and strings left out) and fails on each that names
//! a module on the same floor or above, naming the file and the line.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

fn core_src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../core/src")
}

/// The floors of the map in `lib.rs`: module name → floor (higher stands
/// on lower). Rows look like ``//! | 3 | `control`, `safety` | … |``.
fn floors(lib: &str) -> BTreeMap<String, u32> {
    let mut map = BTreeMap::new();
    for line in lib.lines() {
        let Some(row) = line.trim_start().strip_prefix("//! |") else {
            continue;
        };
        let mut cells = row.split('|');
        let (Some(floor), Some(modules)) = (cells.next(), cells.next()) else {
            continue;
        };
        let Ok(floor) = floor.trim().parse::<u32>() else {
            continue;
        };
        for m in modules.split(',') {
            let m = m.trim().trim_matches('`');
            assert!(
                !m.is_empty(),
                "lib.rs: an empty module name on floor {floor}"
            );
            assert!(
                map.insert(m.to_string(), floor).is_none(),
                "lib.rs: `{m}` is on two floors"
            );
        }
    }
    map
}

/// `src` with comments, string and char literals blanked (newlines kept, so
/// line numbers stay).
fn strip_comments_and_strings(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = b.to_vec();
    let blank = |out: &mut Vec<u8>, from: usize, to: usize| {
        for c in &mut out[from..to] {
            if *c != b'\n' {
                *c = b' ';
            }
        }
    };
    let mut i = 0;
    while i < b.len() {
        let rest = &b[i..];
        if rest.starts_with(b"//") {
            let end = rest
                .iter()
                .position(|&c| c == b'\n')
                .map_or(b.len(), |n| i + n);
            blank(&mut out, i, end);
            i = end;
        } else if rest.starts_with(b"/*") {
            let (mut depth, mut j) = (0usize, i);
            while j < b.len() {
                if b[j..].starts_with(b"/*") {
                    depth += 1;
                    j += 2;
                } else if b[j..].starts_with(b"*/") {
                    depth -= 1;
                    j += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    j += 1;
                }
            }
            blank(&mut out, i, j);
            i = j;
        } else if (rest.starts_with(b"r#") || rest.starts_with(b"r\"") || rest.starts_with(b"br"))
            && (i == 0 || !is_ident(b[i - 1]))
            && raw_string_len(rest).is_some()
        {
            let n = raw_string_len(rest).unwrap_or(1);
            blank(&mut out, i, i + n);
            i += n;
        } else if rest[0] == b'"' {
            let mut j = i + 1;
            while j < b.len() && b[j] != b'"' {
                j += if b[j] == b'\\' { 2 } else { 1 };
            }
            blank(&mut out, i, (j + 1).min(b.len()));
            i = j + 1;
        } else if rest[0] == b'\'' {
            // A char literal ('x', '\n', '\u{..}', 'é'), not a lifetime.
            let close = if rest.get(1) == Some(&b'\\') {
                rest.iter().skip(2).position(|&c| c == b'\'').map(|n| n + 2)
            } else {
                let ch = src[i + 1..].chars().next().map_or(1, char::len_utf8);
                (rest.get(1 + ch) == Some(&b'\'')).then_some(1 + ch)
            };
            match close {
                Some(n) => {
                    blank(&mut out, i, i + n + 1);
                    i += n + 1;
                }
                None => i += 1,
            }
        } else {
            i += 1;
        }
    }
    String::from_utf8(out).unwrap_or_default()
}

/// The length of the raw string literal `r#"…"#` (or `br"…"`) at the start
/// of `s`, if one starts there.
fn raw_string_len(s: &[u8]) -> Option<usize> {
    let mut i = usize::from(s.first() == Some(&b'b'));
    if s.get(i) != Some(&b'r') {
        return None;
    }
    i += 1;
    let hashes = s[i..].iter().take_while(|&&c| c == b'#').count();
    i += hashes;
    if s.get(i) != Some(&b'"') {
        return None;
    }
    let close: Vec<u8> = std::iter::once(b'"')
        .chain(std::iter::repeat_n(b'#', hashes))
        .collect();
    let body = i + 1;
    s[body..]
        .windows(close.len())
        .position(|w| w == close.as_slice())
        .map(|n| body + n + close.len())
}

fn is_ident(c: u8) -> bool {
    c.is_ascii_alphanumeric() || c == b'_'
}

/// Blanks every item under a `#[cfg(…)]` that holds `test` (and not
/// `not(test)`): the attribute, the attributes after it, and the item up to
/// its `;` or the `}` closing its body.
fn strip_test_items(src: &str) -> String {
    let mut out = src.as_bytes().to_vec();
    let b = src.as_bytes();
    let mut from = 0;
    while let Some(n) = src[from..].find("#[cfg(") {
        let start = from + n;
        let Some(close) = src[start..].find(']') else {
            break;
        };
        let attr = &src[start..start + close];
        from = start + close;
        let words: Vec<&str> = attr
            .split(|c: char| !(c.is_alphanumeric() || c == '_'))
            .collect();
        if !words.contains(&"test") || attr.contains("not(test)") {
            continue;
        }
        let (mut depth, mut j, mut opened_brace) = (0i32, start + close + 1, false);
        while j < b.len() {
            match b[j] {
                b'(' | b'[' => depth += 1,
                b')' | b']' => depth -= 1,
                b'{' => {
                    depth += 1;
                    opened_brace = true;
                }
                b'}' => {
                    depth -= 1;
                    if depth == 0 && opened_brace {
                        j += 1;
                        break;
                    }
                }
                b';' if depth == 0 => {
                    j += 1;
                    break;
                }
                _ => {}
            }
            j += 1;
        }
        for c in &mut out[start..j] {
            if *c != b'\n' {
                *c = b' ';
            }
        }
        from = j;
    }
    String::from_utf8(out).unwrap_or_default()
}

/// One import: the module it names, at `line` (1-based).
struct Import {
    line: usize,
    module: String,
}

/// The first-level modules named by every `crate::` path of `src`, and by
/// every `super::super::…` that climbs to the crate root from a file
/// `depth` modules down (`control/pid.rs` is 2).
fn imports(src: &str, depth: usize) -> Vec<Import> {
    let b = src.as_bytes();
    let mut out = Vec::new();
    let root = "super::".repeat(depth);
    let mut starts: Vec<(usize, usize)> = Vec::new();
    for (pat, skip) in [("crate::", "crate::".len()), (root.as_str(), root.len())] {
        let mut i = 0;
        while let Some(n) = src[i..].find(pat) {
            let at = i + n;
            i = at + skip;
            let before = at.checked_sub(1).map(|j| b[j]);
            // `super::super::` inside a longer chain starts where the chain does.
            if before.is_some_and(|c| is_ident(c) || c == b'$' || c == b':') {
                continue;
            }
            starts.push((at, skip));
        }
    }
    starts.sort_unstable();
    for (at, skip) in starts {
        let line = src[..at].matches('\n').count() + 1;
        let rest = src[at + skip..].trim_start_matches("super::");
        if rest.starts_with('{') {
            // A group: the first name of each entry at its top level.
            let (mut depth, mut entry_start) = (0i32, true);
            let mut name = String::new();
            for c in rest.chars() {
                match c {
                    '{' => {
                        depth += 1;
                        if depth == 1 {
                            entry_start = true;
                        }
                    }
                    '}' => {
                        depth -= 1;
                        if depth == 0 {
                            break;
                        }
                    }
                    ',' if depth == 1 => entry_start = true,
                    c if depth == 1 && entry_start && (c.is_alphanumeric() || c == '_') => {
                        name.push(c)
                    }
                    _ if depth == 1 && entry_start && !name.is_empty() => {
                        out.push(Import {
                            line,
                            module: std::mem::take(&mut name),
                        });
                        entry_start = false;
                    }
                    _ => {}
                }
            }
            if !name.is_empty() {
                out.push(Import { line, module: name });
            }
        } else {
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if !name.is_empty() {
                out.push(Import { line, module: name });
            }
        }
    }
    out
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .flatten()
        .map(|e| e.path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The first-level module a file of `core/src` belongs to (`None` for
/// `lib.rs`, the crate root).
fn module_of(rel: &Path) -> Option<String> {
    let first = rel.components().next()?.as_os_str().to_str()?;
    let name = first.strip_suffix(".rs").unwrap_or(first);
    (name != "lib").then(|| name.to_string())
}

/// Every import of core that runs up a floor or sideways, as
/// `file:line: a -> b (floor x -> y)`.
fn violations() -> (Vec<String>, usize) {
    let src = core_src();
    let lib = fs::read_to_string(src.join("lib.rs")).expect("core/src/lib.rs");
    let floors = floors(&lib);
    assert!(floors.len() > 5, "lib.rs holds no map of floors");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let (mut bad, mut checked) = (Vec::new(), 0);
    for path in files {
        let rel = path.strip_prefix(&src).unwrap_or(&path).to_path_buf();
        let Some(module) = module_of(&rel) else {
            continue;
        };
        let Some(&own) = floors.get(&module) else {
            bad.push(format!(
                "core/src/{}: module `{module}` is on no floor of lib.rs's map",
                rel.display()
            ));
            continue;
        };
        let text = fs::read_to_string(&path).unwrap_or_default();
        let code = strip_test_items(&strip_comments_and_strings(&text));
        // `a.rs` and `a/mod.rs` are one module down, `a/b.rs` two.
        let depth = rel.components().count() - usize::from(rel.ends_with("mod.rs"));
        for imp in imports(&code, depth) {
            if imp.module == module || imp.module == "self" {
                continue;
            }
            checked += 1;
            match floors.get(&imp.module) {
                Some(&to) if to < own => {}
                Some(&to) => bad.push(format!(
                    "core/src/{}:{}: `{module}` (floor {own}) imports `{}` (floor {to})",
                    rel.display(),
                    imp.line,
                    imp.module
                )),
                None => bad.push(format!(
                    "core/src/{}:{}: `{}` is on no floor of lib.rs's map",
                    rel.display(),
                    imp.line,
                    imp.module
                )),
            }
        }
    }
    (bad, checked)
}

#[test]
fn every_import_of_core_runs_down_a_floor() {
    let (bad, checked) = violations();
    println!(
        "{} of {checked} imports of core run up or across a floor",
        bad.len()
    );
    assert!(
        checked > 100,
        "only {checked} imports found: is the reader broken?"
    );
    assert!(
        bad.is_empty(),
        "{} of {checked} imports of core run up or across a floor (map: core/src/lib.rs):\n{}",
        bad.len(),
        bad.join("\n")
    );
}

#[test]
fn every_module_of_lib_rs_is_on_the_map() {
    let lib = fs::read_to_string(core_src().join("lib.rs")).expect("core/src/lib.rs");
    let floors = floors(&lib);
    for line in lib.lines() {
        if let Some(m) = line
            .trim()
            .strip_prefix("pub mod ")
            .and_then(|m| m.strip_suffix(';'))
        {
            assert!(
                floors.contains_key(m),
                "lib.rs: `pub mod {m}` is on no floor of the map"
            );
        }
    }
}

/// The reader finds what it must: a grouped import, a path in an
/// expression, and nothing in comments, strings or test modules.
#[test]
fn the_reader_sees_imports_and_skips_tests_comments_and_strings() {
    let src = "use crate::{a::X, b::{self, Y}, c};\n\
               // crate::d\n\
               fn f() { let s = \"crate::e\"; crate::g::h(); }\n\
               #[cfg(test)]\nmod tests { use crate::i; }\n\
               #[cfg(all(test, feature = \"std\"))]\nfn t() { crate::j(); }\n\
               let r = r#\"crate::k\"#; let c = '\"'; crate::l::m;\n\
               use super::n; use super::super::o::P; use super::super::super::q;\n";
    let code = strip_test_items(&strip_comments_and_strings(src));
    let got: Vec<(usize, String)> = imports(&code, 2)
        .into_iter()
        .map(|i| (i.line, i.module))
        .collect();
    let want: Vec<(usize, String)> = [
        (1, "a"),
        (1, "b"),
        (1, "c"),
        (3, "g"),
        (8, "l"),
        (9, "o"),
        (9, "q"),
    ]
    .into_iter()
    .map(|(l, m)| (l, m.to_string()))
    .collect();
    assert_eq!(got, want);
}
