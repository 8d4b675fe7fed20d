//! The layers of strata-core: each top-level module of `core/src` uses only the modules
//! before it in [`ORDER`], so the engine reads from the bottom up and no two modules need
//! each other.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// The top-level modules of strata-core, lowest first: errors, files and the ranges of
/// values under everything; the math, a generic solver, Lie brackets and steering of driftless systems, and the model; collision over the
/// model's shapes; the SRDF (allowed collisions); vision (cameras, tags, pose estimates);
/// the constraint graph and the parts it is made of (grippers, handles, contact surfaces);
/// the cell, built from all of these, which owns its parts; planning on a cell and its
/// graph; control, needed only while a plan runs; recording; execution, which runs a
/// plan with controllers and cameras and writes what happens into a recording; and fault
/// sweeps, which run executions over random draws of the simulator's faults.
const ORDER: &[&str] = &[
    "error",
    "fs",
    "bounds",
    "math",
    "solve",
    "lie",
    "model",
    "collision",
    "srdf",
    "vision",
    "graph",
    "cell",
    "plan",
    "control",
    "record",
    "exec",
    "sweep",
];

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../core/src")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

fn is_ident(ch: char) -> bool {
    ch.is_alphanumeric() || ch == '_'
}

/// `src` with comments and string and character literals blanked (newlines kept, so
/// line numbers hold): a path named in a doc comment or a message is no dependency.
fn code_only(src: &str) -> String {
    let c: Vec<char> = src.chars().collect();
    let at = |i: usize| c.get(i).copied().unwrap_or('\0');
    let starts = |i: usize, s: &str| s.chars().enumerate().all(|(k, ch)| at(i + k) == ch);
    let quoted = |open: usize, quote: char| {
        let mut k = open + 1;
        while c[k] != quote {
            k += if c[k] == '\\' { 2 } else { 1 };
        }
        k + 1
    };
    // Where the comment or literal starting at `i` ends (one past its last character).
    let end_of = |i: usize| -> Option<usize> {
        if starts(i, "//") {
            return Some((i..c.len()).find(|&k| c[k] == '\n').unwrap_or(c.len()));
        }
        if starts(i, "/*") {
            let (mut k, mut depth) = (i, 0);
            loop {
                if starts(k, "/*") {
                    depth += 1;
                    k += 2;
                } else if starts(k, "*/") {
                    depth -= 1;
                    k += 2;
                    if depth == 0 {
                        return Some(k);
                    }
                } else {
                    k += 1;
                }
            }
        }
        if i > 0 && is_ident(c[i - 1]) {
            return None;
        }
        let raw = if starts(i, "r") {
            1
        } else if starts(i, "br") {
            2
        } else {
            0
        };
        let hashes = (i + raw..).take_while(|&k| at(k) == '#').count();
        if raw > 0 && at(i + raw + hashes) == '"' {
            // A raw string ends at a quote followed by as many hashes as opened it.
            let close = format!("\"{}", "#".repeat(hashes));
            let from = i + raw + hashes + 1;
            return Some((from..).find(|&k| starts(k, &close)).unwrap() + close.len());
        }
        if at(i) == '"' {
            return Some(quoted(i, '"'));
        }
        if starts(i, "b\"") {
            return Some(quoted(i + 1, '"'));
        }
        // A character literal; a lifetime has no closing quote.
        if at(i) == '\'' && (at(i + 1) == '\\' || at(i + 2) == '\'') {
            return Some(quoted(i, '\''));
        }
        None
    };
    let mut out = String::with_capacity(src.len());
    let mut i = 0;
    while i < c.len() {
        match end_of(i) {
            Some(end) => {
                for &ch in &c[i..end] {
                    out.push(if ch == '\n' { '\n' } else { ' ' });
                }
                i = end;
            }
            None => {
                out.push(c[i]);
                i += 1;
            }
        }
    }
    out
}

/// The root items that `code` (of a module `depth` levels below the crate root) names,
/// with their lines: the first segment after `crate::` (that of each item of a
/// `crate::{…}` group), and after a `super::` chain that climbs to the root, inline
/// modules counted.
fn root_refs(code: &str, depth: usize) -> Vec<(usize, String)> {
    let c: Vec<char> = code.chars().collect();
    let word_at = |i: usize| -> String { c[i..].iter().take_while(|ch| is_ident(**ch)).collect() };
    let skip_space = |i: usize| {
        (i..c.len())
            .find(|&k| !c[k].is_whitespace())
            .unwrap_or(c.len())
    };
    // The word that ends just before `end` (spaces skipped), and where it starts.
    let word_before = |end: usize| {
        let end = (0..end)
            .rev()
            .find(|&k| !c[k].is_whitespace())
            .map_or(0, |k| k + 1);
        let start = (0..end)
            .rev()
            .find(|&k| !is_ident(c[k]))
            .map_or(0, |k| k + 1);
        (c[start..end].iter().collect::<String>(), start)
    };
    let path_sep = |k: usize| c.get(k) == Some(&':') && c.get(k + 1) == Some(&':');
    let line_of = |k: usize| 1 + c[..k].iter().filter(|ch| **ch == '\n').count();
    let mut out = Vec::new();
    // For each open brace, whether it opened an inline `mod name { … }`.
    let mut braces: Vec<bool> = Vec::new();
    let mut i = 0;
    while i < c.len() {
        let fresh = is_ident(c[i]) && !(i > 0 && is_ident(c[i - 1]) || i > 1 && path_sep(i - 2));
        if c[i] == '{' {
            let (name, start) = word_before(i);
            braces.push(!name.is_empty() && word_before(start).0 == "mod");
        } else if c[i] == '}' {
            braces.pop();
        } else if fresh {
            let word = word_at(i);
            let mut j = i + word.len();
            let to_root = match word.as_str() {
                "crate" => path_sep(j),
                "super" => {
                    let mut ups = 1;
                    while path_sep(j) && word_at(skip_space(j + 2)) == "super" {
                        ups += 1;
                        j = skip_space(j + 2) + "super".len();
                    }
                    path_sep(j) && ups >= depth + braces.iter().filter(|m| **m).count()
                }
                _ => false,
            };
            if to_root {
                let k = skip_space(j + 2);
                if c[k] == '{' {
                    let (mut level, mut item) = (0, false);
                    for (n, &ch) in c.iter().enumerate().skip(k) {
                        match ch {
                            '{' => {
                                level += 1;
                                item = level == 1;
                            }
                            '}' if level == 1 => break,
                            '}' => level -= 1,
                            ',' if level == 1 => item = true,
                            ch if is_ident(ch) && item => {
                                out.push((line_of(n), word_at(n)));
                                item = false;
                            }
                            _ => {}
                        }
                    }
                } else {
                    out.push((line_of(i), word_at(k)));
                }
            }
            i = j;
            continue;
        }
        i += 1;
    }
    out
}

#[test]
fn layering_scanner_finds_every_form() {
    let code = code_only(concat!(
        "use crate::{a::B, c, d::{e, f}};\n",
        "// crate::comment\n",
        "/* crate::block */ let s = \"crate::string\"; let r = r#\"crate::raw\"#;\n",
        "let x = crate::g::h(); let l: &'static str = \"'\"; let q = '\\'';\n",
        "fn f() { super::super::i::j(); super::k(); other::crate::x(); }\n",
        "mod tests { use super::super::m; use super::super::super::n; }\n",
        "use crate::{\n    o,\n    p::q,\n};\n",
    ));
    let found = root_refs(&code, 2);
    let want = [
        (1, "a"),
        (1, "c"),
        (1, "d"),
        (4, "g"),
        (5, "i"),
        (6, "n"),
        (8, "o"),
        (9, "p"),
    ];
    let want: Vec<(usize, String)> = want.iter().map(|(l, s)| (*l, s.to_string())).collect();
    assert_eq!(found, want);
}

#[test]
fn core_modules_import_only_earlier_layers() {
    let lib = code_only(&std::fs::read_to_string(src().join("lib.rs")).unwrap());
    // Each statement's words, attributes left out.
    let statements: Vec<Vec<&str>> = lib
        .split(';')
        .map(|s| s.rsplit_once(']').map_or(s, |(_, rest)| rest))
        .map(|s| s.split_whitespace().collect())
        .collect();
    let after = |words: &[&str], key: &str| {
        let k = words.iter().position(|w| *w == key)?;
        Some(words[k + 1..].concat())
    };
    let declared: BTreeSet<String> = statements.iter().filter_map(|s| after(s, "mod")).collect();
    let placed: BTreeSet<String> = ORDER.iter().map(|m| m.to_string()).collect();
    assert_eq!(
        declared, placed,
        "core/src/lib.rs declares these modules and ORDER places those: place every module"
    );
    // Items the root re-exports from a module (`crate::Error` is `error`'s).
    let mut reexported: Vec<(String, String)> = Vec::new();
    for path in statements.iter().filter_map(|s| after(s, "use")) {
        let (module, names) = path.split_once("::").unwrap();
        for name in names
            .split(|ch: char| !is_ident(ch))
            .filter(|n| !n.is_empty())
        {
            reexported.push((name.to_string(), module.to_string()));
        }
    }
    let rank = |m: &str| ORDER.iter().position(|x| *x == m);
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    files.sort();
    let mut wrong = Vec::new();
    for path in &files {
        let rel = path.strip_prefix(src()).unwrap();
        let parts: Vec<String> = rel
            .with_extension("")
            .iter()
            .map(|p| p.to_string_lossy().into_owned())
            .collect();
        if parts == ["lib"] {
            continue;
        }
        let module = parts[0].as_str();
        let depth = parts.len() - usize::from(parts.len() > 1 && parts[parts.len() - 1] == "mod");
        let own = rank(module).unwrap();
        let code = code_only(&std::fs::read_to_string(path).unwrap());
        for (line, item) in root_refs(&code, depth) {
            let target = match reexported.iter().find(|(n, _)| *n == item) {
                Some((_, m)) => m.as_str(),
                None if rank(&item).is_some() => item.as_str(),
                None => {
                    wrong.push(format!(
                        "core/src/{}:{line}: `{item}` is neither a module of the crate nor a re-export of its root",
                        rel.display()
                    ));
                    continue;
                }
            };
            if rank(target).unwrap() > own {
                wrong.push(format!(
                    "core/src/{}:{line}: `{module}` uses `{target}`, a later layer",
                    rel.display()
                ));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "the layers of strata-core are, lowest first, {}; a module uses only earlier ones:\n{}",
        ORDER.join(" → "),
        wrong.join("\n")
    );
}
