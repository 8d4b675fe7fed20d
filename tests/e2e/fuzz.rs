//! The project's own fuzzing: four seeded generators of bad input, careless or
//! hostile — URDF mutations, script calls over every registered function's signature,
//! plan-file corruption and sandbox escape attempts. Each runs a bounded number of cases and
//! asserts no panic, no signal, no case over its time limit, no NaN in a result that
//! succeeded, and nothing read or written outside the sandbox.
//!
//! Deterministic per seed: `STRATA_FUZZ_SEED` (default [`DEFAULT_SEED`]) and
//! `STRATA_FUZZ_CASES` (cases per generator; each has a default sized for CI) choose the
//! run, `STRATA_FUZZ_VERBOSE=1` prints every case before it runs (to find the one that
//! takes the process down, should one ever abort it). A failure names the generator, the
//! seed and the case, and prints the case's input.
//!
//!   STRATA_FUZZ_CASES=100000 STRATA_FUZZ_SEED=7 cargo test --release -p strata-tests --test e2e -- fuzz

use crate::file;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rhai::Dynamic;
use serde_json::Value;
use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use strata_core::model::{forward_kinematics, Data, Model};
use strata_dsl::sandbox::Limits;
use strata_dsl::{Session, SessionOptions};

/// The seed when `STRATA_FUZZ_SEED` is not set.
const DEFAULT_SEED: u64 = 20_240_610;

fn seed() -> u64 {
    std::env::var("STRATA_FUZZ_SEED")
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(DEFAULT_SEED)
}

/// Cases for one generator: `STRATA_FUZZ_CASES`, or the generator's CI default.
fn cases(default: usize) -> usize {
    std::env::var("STRATA_FUZZ_CASES")
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(default)
}

/// `STRATA_FUZZ_ONLY=i`: run only case `i` (for the script generator, the cases of its
/// session up to `i`), to reproduce a failure.
fn only() -> Option<usize> {
    std::env::var("STRATA_FUZZ_ONLY")
        .ok()
        .and_then(|s| s.trim().parse().ok())
}

/// Whether case `i` runs in this run (all do, unless `STRATA_FUZZ_ONLY` is set).
fn runs(i: usize) -> bool {
    only().is_none_or(|o| o == i)
}

fn verbose() -> bool {
    std::env::var_os("STRATA_FUZZ_VERBOSE").is_some_and(|v| v != "0" && !v.is_empty())
}

/// The random source of case `i` of generator `generator`: each case is reproducible alone.
fn case_rng(generator: u64, i: usize) -> ChaCha8Rng {
    let mut x = seed() ^ generator.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (i as u64) << 20;
    // splitmix64, so that neighbouring seeds and cases share nothing.
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ChaCha8Rng::seed_from_u64(x ^ (x >> 31))
}

fn pick<'a, T>(rng: &mut ChaCha8Rng, items: &'a [T]) -> &'a T {
    &items[rng.random_range(0..items.len())]
}

fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic with no message".into())
}

/// What one generator found: cases run, failures (each with its reproducer), the slowest
/// case, and counters to report.
#[derive(Debug, Default)]
struct Report {
    cases: usize,
    failures: Vec<String>,
    slowest: (Duration, String),
    counts: BTreeMap<String, usize>,
    /// A few messages of each kind, printed with the figures.
    examples: BTreeMap<String, Vec<String>>,
}

impl Report {
    fn fail(&mut self, generator: &str, case: usize, what: &str, input: &str) {
        if self.failures.len() < 20 {
            let input = elide(input);
            let input: String = if input.len() > 4000 {
                format!("{}… ({} bytes)", &input[..floor(&input, 4000)], input.len())
            } else {
                input.to_string()
            };
            self.failures.push(format!(
                "{generator} case {case} (STRATA_FUZZ_SEED={}): {what}\n--- input ---\n{input}\n-------------",
                seed()
            ));
        } else if self.failures.len() == 20 {
            self.failures.push("… more failures left out".into());
        }
    }
    fn timed(&mut self, took: Duration, what: impl FnOnce() -> String) {
        if took > self.slowest.0 {
            self.slowest = (took, what());
        }
    }
    fn count(&mut self, what: &str) {
        *self.counts.entry(what.to_string()).or_default() += 1;
    }
    fn example(&mut self, what: &str, text: &str) {
        let v = self.examples.entry(what.to_string()).or_default();
        if v.len() < 4 && !v.iter().any(|t| t == text) {
            v.push(text.chars().take(240).collect());
        }
    }
    fn finish(self, name: &str, started: Instant) {
        eprintln!(
            "fuzz {name}: {} cases in {:.1} s (seed {}), slowest {:.3} s: {}\n  {:?}",
            self.cases,
            started.elapsed().as_secs_f64(),
            seed(),
            self.slowest.0.as_secs_f64(),
            self.slowest.1.chars().take(600).collect::<String>(),
            self.counts
        );
        if verbose() || std::env::var_os("STRATA_FUZZ_EXAMPLES").is_some() {
            for (k, v) in &self.examples {
                eprintln!("  {k}:\n    {}", v.join("\n    "));
            }
        }
        assert!(
            self.failures.is_empty(),
            "fuzz {name}: {} failure(s):\n{}",
            self.failures.len(),
            self.failures.join("\n")
        );
    }
}

/// `s` with every run of more than 60 equal characters shortened, for reports.
fn elide(s: &str) -> String {
    let mut out = String::new();
    let mut run = (None, 0usize);
    for c in s.chars() {
        if run.0 == Some(c) {
            run.1 += 1;
        } else {
            if run.1 > 60 {
                out.push_str(&format!("…(×{})", run.1));
            }
            run = (Some(c), 1);
        }
        if run.1 <= 60 {
            out.push(c);
        }
    }
    if run.1 > 60 {
        out.push_str(&format!("…(×{})", run.1));
    }
    out
}

/// The largest char boundary at or below `i`.
fn floor(s: &str, i: usize) -> usize {
    let mut i = i.min(s.len());
    while !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// Run a generator on a worker thread, watched: the worker says when each case starts, and
/// a case that runs longer than `limit` fails the test with its description (a hang is a
/// failure, not a stuck CI run). A panic that escapes the worker's own `catch_unwind`
/// fails the test too.
fn watched(
    name: &'static str,
    limit: Duration,
    work: impl FnOnce(&dyn Fn(usize, &dyn Fn() -> String)) -> Report + Send + 'static,
) -> Report {
    let (tx, rx) = mpsc::channel::<(usize, String)>();
    let worker = std::thread::Builder::new()
        .name(format!("fuzz-{name}"))
        .spawn(move || {
            let verbose = verbose();
            let started = move |i: usize, what: &dyn Fn() -> String| {
                let w = if verbose {
                    let w = what();
                    eprintln!("fuzz {name} case {i}:\n{w}");
                    w
                } else {
                    String::new()
                };
                let _ = tx.send((i, w));
            };
            work(&started)
        })
        .unwrap();
    let mut last = (usize::MAX, String::new());
    loop {
        match rx.recv_timeout(limit) {
            Ok(m) => last = m,
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
            Err(mpsc::RecvTimeoutError::Timeout) => panic!(
                "fuzz {name}: case {} (STRATA_FUZZ_SEED={}) ran longer than {limit:?}; rerun with STRATA_FUZZ_VERBOSE=1 to see it{}",
                last.0,
                seed(),
                if last.1.is_empty() { String::new() } else { format!(":\n{}", last.1) }
            ),
        }
    }
    match worker.join() {
        Ok(r) => r,
        Err(p) => std::panic::resume_unwind(p),
    }
}

/// A fresh scratch folder under the temporary folder.
fn scratch(tag: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let dir =
        std::env::temp_dir().join(format!("strata-fuzz-{tag}-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Copies of the repository's robots (URDFs, SRDFs, the `hpp/` ones) into `dir/robots`, so
/// that a script under fuzzing can write anything its sandbox allows without touching the
/// repository.
fn copy_robots(dir: &Path) {
    let to = dir.join("robots");
    std::fs::create_dir_all(to.join("hpp")).unwrap();
    for sub in ["", "hpp"] {
        for e in std::fs::read_dir(file("robots").join(sub)).unwrap() {
            let p = e.unwrap().path();
            if p.is_file() {
                std::fs::copy(&p, to.join(sub).join(p.file_name().unwrap())).unwrap();
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// 1. URDF mutations.
// ---------------------------------------------------------------------------------------

/// Every URDF of the repository: `robots/`, and the fixtures (example-robot-data's too).
fn urdf_corpus() -> Vec<(String, String)> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "urdf") {
                out.push(p);
            }
        }
    }
    let mut paths = Vec::new();
    walk(&file("robots"), &mut paths);
    walk(&file("tests/fixtures"), &mut paths);
    paths.sort();
    let root = crate::root();
    paths
        .into_iter()
        .map(|p| {
            let name = p
                .strip_prefix(&root)
                .unwrap_or(&p)
                .display()
                .to_string()
                .replace("tests/../", "");
            (name, std::fs::read_to_string(&p).unwrap())
        })
        .collect()
}

/// Replacements for a number: the extremes and non-numbers.
const BAD_NUMBERS: &[&str] = &[
    "NaN",
    "nan",
    "inf",
    "-inf",
    "infinity",
    "1e308",
    "-1e308",
    "1.7976931348623157e308",
    "1e309",
    "-1e999",
    "1e-320",
    "-1e-320",
    "-0",
    "0",
    "-1",
    "1e20",
    "-1e20",
    "",
    "x",
    "1 2",
    "1 2 3 4",
    "0x10",
    "+1",
    "1,2",
    "   ",
    "1e",
    ".",
    "--1",
    "9223372036854775808",
];

/// Attribute values, as byte ranges of `text` (inside the quotes).
fn attribute_values(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i + 1 < b.len() {
        if b[i] == b'=' && (b[i + 1] == b'"' || b[i + 1] == b'\'') {
            let q = b[i + 1];
            if let Some(k) = b[i + 2..].iter().position(|&c| c == q) {
                out.push((i + 2, i + 2 + k));
                i += 2 + k + 1;
                continue;
            }
        }
        i += 1;
    }
    out
}

/// Whole attributes ` name="value"`, as byte ranges (leading space included).
fn attributes(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    attribute_values(text)
        .into_iter()
        .filter_map(|(s, e)| {
            let eq = s.checked_sub(2)?;
            let mut k = eq;
            while k > 0 && !b[k - 1].is_ascii_whitespace() && b[k - 1] != b'<' {
                k -= 1;
            }
            (k > 0 && b[k - 1].is_ascii_whitespace()).then_some((k - 1, e + 1))
        })
        .collect()
}

/// Numbers inside attribute values, as byte ranges.
fn numbers_in(text: &str) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (s, e) in attribute_values(text) {
        let v = &text[s..e];
        let mut k = 0;
        for tok in v.split(' ') {
            if !tok.is_empty() && tok.parse::<f64>().is_ok() {
                out.push((s + k, s + k + tok.len()));
            }
            k += tok.len() + 1;
        }
    }
    out
}

/// Elements as (start, end, name): a tolerant scan (the text may already be mutated).
fn elements(text: &str) -> Vec<(usize, usize, String)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut stack: Vec<(usize, String)> = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if b[i] != b'<' {
            i += 1;
            continue;
        }
        let Some(close) = b[i..].iter().position(|&c| c == b'>').map(|k| i + k) else {
            break;
        };
        let tag = &text[i + 1..close];
        if tag.starts_with('?') || tag.starts_with('!') {
        } else if let Some(name) = tag.strip_prefix('/') {
            let name = name.trim();
            if let Some(pos) = stack.iter().rposition(|(_, n)| n == name) {
                let (start, n) = stack.remove(pos);
                stack.truncate(pos);
                out.push((start, close + 1, n));
            }
        } else {
            let name: String = tag
                .chars()
                .take_while(|c| !c.is_whitespace() && *c != '/')
                .collect();
            if tag.ends_with('/') {
                out.push((i, close + 1, name));
            } else {
                stack.push((i, name));
            }
        }
        i = close + 1;
    }
    out
}

/// Values of `name="..."` attributes of elements called `element`.
fn names_of(text: &str, element: &str) -> Vec<String> {
    elements(text)
        .into_iter()
        .filter(|(_, _, n)| n == element)
        .filter_map(|(s, e, _)| {
            let t = &text[s..e];
            let k = t.find(" name=\"")? + 7;
            let end = t[k..].find('"')?;
            Some(t[k..k + end].to_string())
        })
        .collect()
}

/// One random mutation of a URDF text; returns what it did.
fn mutate_urdf(rng: &mut ChaCha8Rng, text: &mut String) -> String {
    let kind = rng.random_range(0..14);
    match kind {
        0..=2 => {
            let nums = numbers_in(text);
            if nums.is_empty() {
                return "no number to replace".into();
            }
            let (s, e) = *pick(rng, &nums);
            let by = *pick(rng, BAD_NUMBERS);
            let was = text[s..e].to_string();
            text.replace_range(s..e, by);
            format!("number `{was}` at byte {s} -> `{by}`")
        }
        3 => {
            let attrs = attributes(text);
            if attrs.is_empty() {
                return "no attribute".into();
            }
            let (s, e) = *pick(rng, &attrs);
            let was = text[s..e].to_string();
            text.replace_range(s..e, "");
            format!("attribute `{}` deleted", was.trim())
        }
        4 => {
            let attrs = attributes(text);
            if attrs.is_empty() {
                return "no attribute".into();
            }
            let (s, e) = *pick(rng, &attrs);
            let copy = text[s..e].to_string();
            let n = *pick(rng, &[1usize, 1, 2, 300]);
            text.insert_str(e, &copy.repeat(n));
            format!("attribute `{}` duplicated ×{n}", copy.trim())
        }
        5 => {
            let els = elements(text);
            if els.len() < 2 {
                return "no element".into();
            }
            let (s, e, n) = pick(rng, &els[..els.len() - 1]).clone();
            text.replace_range(s..e, "");
            format!("element <{n}> at byte {s} deleted")
        }
        6 => {
            let els = elements(text);
            if els.len() < 2 {
                return "no element".into();
            }
            let (s, e, n) = pick(rng, &els[..els.len() - 1]).clone();
            let copy = text[s..e].to_string();
            let times = *pick(rng, &[1usize, 1, 3, 50]);
            text.insert_str(e, &copy.repeat(times));
            format!("element <{n}> at byte {s} duplicated ×{times}")
        }
        7 => {
            let els = elements(text);
            if els.is_empty() {
                return "no element".into();
            }
            let (s, e, n) = pick(rng, &els).clone();
            let depth = *pick(rng, &[2usize, 64, 127, 128, 129, 1000, 20_000]);
            let tag = *pick(rng, &["origin", &n, "x", "link"]);
            let open = format!("<{tag}>").repeat(depth);
            let close = format!("</{tag}>").repeat(depth);
            text.insert_str(e, &close);
            text.insert_str(s, &open);
            format!("element <{n}> wrapped in {depth} <{tag}>")
        }
        8 => {
            let cut = rng.random_range(0..=text.len());
            let cut = floor(text, cut);
            text.truncate(cut);
            format!("truncated at byte {cut}")
        }
        9 => {
            let els = elements(text);
            if els.is_empty() {
                return "no element".into();
            }
            let (s, _, n) = pick(rng, &els).clone();
            let to = *pick(
                rng,
                &[
                    "joint",
                    "link",
                    "robot",
                    "mimic",
                    "limit",
                    "xacro:macro",
                    "",
                    "Link",
                    "a b",
                ],
            );
            text.replace_range(s + 1..s + 1 + n.len(), to);
            format!("tag <{n}> at byte {s} renamed <{to}> (its end tag kept)")
        }
        10 => {
            let types: Vec<(usize, usize)> = attribute_values(text)
                .into_iter()
                .filter(|&(s, _)| text[..s].ends_with("type=\""))
                .collect();
            if types.is_empty() {
                return "no type".into();
            }
            let (s, e) = *pick(rng, &types);
            let to = *pick(
                rng,
                &[
                    "revolute",
                    "continuous",
                    "prismatic",
                    "fixed",
                    "floating",
                    "planar",
                    "spherical",
                    "",
                    "REVOLUTE",
                ],
            );
            let was = text[s..e].to_string();
            text.replace_range(s..e, to);
            format!("type `{was}` -> `{to}`")
        }
        11 => {
            let joints: Vec<(usize, usize, String)> = elements(text)
                .into_iter()
                .filter(|(s, e, n)| n == "joint" && !text[*s..*e].ends_with("/>"))
                .collect();
            let names = names_of(text, "joint");
            if joints.is_empty() || names.is_empty() {
                return "no joint".into();
            }
            let (_, e, _) = pick(rng, &joints).clone();
            let of = pick(rng, &names).clone();
            let of = if rng.random_bool(0.1) {
                "ghost".to_string()
            } else {
                of
            };
            let m = *pick(
                rng,
                &["1", "-1", "0", "1e308", "NaN", "1000", "1001", "inf"],
            );
            let o = *pick(rng, &["0", "1e308", "-inf", "NaN", "0.5"]);
            let at = e - "</joint>".len();
            text.insert_str(
                at,
                &format!("<mimic joint=\"{of}\" multiplier=\"{m}\" offset=\"{o}\"/>"),
            );
            format!("mimic of `{of}` ×{m} + {o} added to the joint ending at byte {e}")
        }
        12 => {
            // Names made to collide, or a link made its own parent.
            let vals: Vec<(usize, usize)> = attribute_values(text)
                .into_iter()
                .filter(|&(s, _)| text[..s].ends_with("link=\"") || text[..s].ends_with("name=\""))
                .collect();
            let links = names_of(text, "link");
            if vals.is_empty() || links.is_empty() {
                return "no name".into();
            }
            let (s, e) = *pick(rng, &vals);
            let to = pick(rng, &links).clone();
            let was = text[s..e].to_string();
            text.replace_range(s..e, &to);
            format!("name `{was}` -> `{to}`")
        }
        _ => {
            // A long chain: a link and a joint appended many times.
            let Some(end) = text.rfind("</robot>") else {
                return "no </robot>".into();
            };
            let Some(parent) = names_of(text, "link").first().cloned() else {
                return "no link".into();
            };
            let n = *pick(rng, &[3usize, 100, 511, 513, 1200]);
            let ty = *pick(rng, &["revolute", "continuous", "prismatic", "fixed"]);
            let mut add = String::new();
            let mut prev = parent;
            for k in 0..n {
                add.push_str(&format!(
                    "<link name=\"chain{k}\"/><joint name=\"chainj{k}\" type=\"{ty}\"><parent link=\"{prev}\"/><child link=\"chain{k}\"/><origin xyz=\"0.001 0 0\" rpy=\"0 0 0.1\"/><axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>\n"
                ));
                prev = format!("chain{k}");
            }
            text.insert_str(end, &add);
            format!("a chain of {n} {ty} joints appended")
        }
    }
}

/// What parsing, and the kinematics of what parsed, gave; `Err` is a failure.
fn check_urdf(text: &str, report: &mut Report) -> Result<(), String> {
    let parsed = catch_unwind(|| Model::from_urdf_str(text))
        .map_err(|p| format!("from_urdf_str panicked: {}", panic_text(&*p)))?;
    match parsed {
        Ok(model) => {
            report.count("parsed");
            let q = model.neutral();
            if q.iter().any(|v| !v.is_finite()) {
                return Err(format!("the neutral configuration is not finite: {q}"));
            }
            let poses = catch_unwind(AssertUnwindSafe(|| {
                let mut data = Data::new(&model);
                forward_kinematics(&model, &mut data, &q);
                data.link_poses
            }))
            .map_err(|p| format!("forward kinematics panicked: {}", panic_text(&*p)))?;
            for (l, p) in poses.iter().enumerate() {
                let t = p.translation.vector;
                let r = p.rotation.coords;
                if t.iter().chain(r.iter()).any(|v| !v.is_finite()) {
                    return Err(format!(
                        "link {l} (`{}`) has a pose that is not finite at the neutral configuration: {p:?}",
                        model.links()[l].name
                    ));
                }
            }
            Ok(())
        }
        Err(e) => {
            let message = e.to_string();
            if message.trim().is_empty() {
                return Err("an error with an empty message".into());
            }
            if let strata_core::Error::Description { line, .. }
            | strata_core::Error::Xacro { line, .. } = &e
            {
                // A description error names its line, and that line is in the text (one
                // past its last when the text ends early).
                let lines = text.lines().count().max(1) as u32;
                if *line == 0 || *line > lines + 1 {
                    return Err(format!(
                        "the error is at line {line} of a text of {lines} lines: {message}"
                    ));
                }
                let kind = if *line == 0 {
                    "refused: line unknown"
                } else {
                    "refused: line given"
                };
                report.count(kind);
                report.example(kind, &message);
            } else {
                report.count("refused: other error");
                report.example("refused: other error", &message);
            }
            Ok(())
        }
    }
}

#[test]
fn fuzz_urdf_mutations() {
    let started = Instant::now();
    let n = cases(16000);
    let report = watched("urdf", Duration::from_secs(30), move |case| {
        let corpus = urdf_corpus();
        assert!(corpus.len() >= 10, "{} URDFs", corpus.len());
        let mut report = Report::default();
        for i in 0..n {
            if !runs(i) {
                continue;
            }
            let mut rng = case_rng(1, i);
            let (name, original) = pick(&mut rng, &corpus).clone();
            let mut text = original.clone();
            let mut done = vec![format!("from {name}")];
            for _ in 0..rng.random_range(1..=4) {
                done.push(mutate_urdf(&mut rng, &mut text));
            }
            case(i, &|| format!("{}\n{text}", done.join("; ")));
            let t = Instant::now();
            let r = check_urdf(&text, &mut report);
            let took = t.elapsed();
            report.timed(took, || format!("case {i}: {}", done.join("; ")));
            if took > Duration::from_secs(10) {
                report.fail("urdf", i, &format!("took {took:?}"), &done.join("; "));
            }
            if let Err(what) = r {
                report.fail("urdf", i, &what, &format!("{}\n{text}", done.join("; ")));
            }
            report.cases += 1;
        }
        report
    });
    assert!(report.counts.get("parsed").copied().unwrap_or(0) > 0 || n < 50);
    report.finish("urdf", started);
}

// ---------------------------------------------------------------------------------------
// 2. Script calls over every registered function's signature.
// ---------------------------------------------------------------------------------------

/// A Rhai string literal for `s`.
fn rhai_str(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (' '..='~').contains(&c) => out.push(c),
            c if (c as u32) <= 0xFFFF => out.push_str(&format!("\\u{:04X}", c as u32)),
            c => out.push_str(&format!("\\U{:08X}", c as u32)),
        }
    }
    out.push('"');
    out
}

/// The values every call draws its arguments from, declared once per session.
const PREAMBLE: &str = r#"
let cell = cell("fuzz");
let ur5 = cell.robot("ur5", "robots/ur5_gripper.urdf");
let table = cell.obstacle("table", box(0.6, 1.0, 0.04), at(0.45, 0.0, -0.02));
let wall = cell.obstacle("wall", box(0.2, 0.04, 0.2), at(0.45, 0.0, 0.1));
let cube = cell.object("box", box(0.05, 0.05, 0.05), at(0.45, -0.25, 0.0251));
let gripper = ur5.gripper("gripper", "wrist_3_link", at(0.0, 0.1373, 0.0).rpy(PI, 0.0, PI / 2), #{ clearance: 0.03 });
let handle = cube.handle("handle", identity().rpy(0.0, PI / 2, 0.0), #{ clearance: 0.025, approach: [1.0, 0.0, 0.0] });
let hole = wall.handle("hole", at(0.0, -0.02, 0.05).rpy(0.0, 0.0, -PI / 2), #{ clearance: 0.02 });
cube.contact("surface", [[-0.025, -0.025, -0.025], [-0.025, 0.025, -0.025], [0.025, 0.025, -0.025], [0.025, -0.025, -0.025]]);
table.contact("top", [[-0.3, -0.5, 0.02], [0.3, -0.5, 0.02], [0.3, 0.5, 0.02], [-0.3, 0.5, 0.02]]);
cell.camera("cam", at(0.45, 0.6, 0.1).quat(0.0, 0.0, 0.73749, -0.67536), #{ fx: 1000.0, width: 1280, height: 960 });
cube.tag(1, 0.04, at(0.0, 0.025, 0.0).rpy(-PI / 2, 0.0, 0.0));
let graph = cell.graph();
let builder = cell.graph_builder();
let home = [0.0, -PI / 2, PI / 2, -PI / 2, -PI / 2, 0.0];
let q_start = cell.config(#{ ur5: home, box: at(0.45, -0.25, 0.0251) });
let q_goal = cell.config(#{ ur5: home, box: at(0.45, 0.25, 0.0251) });
let q_zero = cell.default_config();
let problem = cell.problem(graph, q_start, q_goal);
let tour = cell.problem(graph, q_start, [hole]);
let plan = problem.solve(#{ seed: 1, timeout: 10.0 });
let rules_default = rules();
let rules_open = rules(#{ servo: false });
let nv_zeros = [];
nv_zeros.pad(6, 0.0);
let task_nan = task("bad task", 1, 1.0, |q| #{ value: [parse_float("NaN")], jacobian: [nv_zeros] });
let task_huge = task("huge task", 1, 1.0e308, |q| #{ value: [1.0e308], jacobian: [[1.0e308, 0.0, 0.0, 0.0, 0.0, 0.0]] });
let task_pose = pose_task("tool", "ur5/wrist_3_link", at(0.0, 0.1373, 0.0), 5.0);
let overrides = #{};
overrides[plan.segments[0].edge] = ["bad task", "posture"];
overrides[plan.segments[1].edge] = ["huge task", "tool", "posture"];
let rules_tasks = rules(#{ servo: false, tasks: [task_nan, task_huge, task_pose], overrides: overrides });
let sim_perfect = sim();
let sim_faulty = sim(#{ rate: 50, camera_noise_px: 100.0, drop_rate: 1.0, latency: 10.0, slip: [1.0, -1.0, 1.0, 1.0, -1.0, 1.0], base_error: [10.0, -10.0, 10.0], seed: 3 });
let sim_slow = sim(#{ rate: 1 });
let run = cell.execute(plan, rules_open, sim_perfect);
let pose = at(0.1, 0.2, 0.3).rpy(0.1, 0.2, 0.3);
let far = at(1.0e308, -1.0e308, 1.0e308);
let tiny = at(1.0e-320, 0.0, 0.0).rpy(1.0e-320, 0.0, 0.0);
let shape = box(0.1, 0.2, 0.3);
let ball = sphere(1.0e-9);
let rod = cylinder(1.0e4, 1.0e-6);
let m2 = matrix([[1.0, 2.0], [3.0, 4.0]]);
let m_wide = matrix([[1.0e308, -1.0e308, 1.0e-320, 0.0, 1.0, 2.0]]);
let empty = cell("empty");
let mob = cell("mobile");
let mm = mob.robot("mm", "robots/mobile_manipulator.urdf", #{ mobile: true });
let q_mob = mob.default_config();
// A number carrying a derivative, as a field's closure is given one by a bracket.
let jets = [];
let probe = system([field("probe", 2, |x| { jets.push(x[0]); [x[1], 0.0] }), field("probe2", 2, |x| [0.0, x[0]])]);
probe.bracket("[X1,X2]", [0.3, 0.7]);
let jet = jets[jets.len() - 1];
let fld = field("fld", 2, |x| [x[1], 0.0]);
let sgait = probe.plan([0.5, 0.5], [0.6, 0.6], #{ order: 2 });
let strat = stratified(#{ names: ["x", "y", "l"], contacts: [#{ name: "c", gap: "l" }], fields: [#{ field: field("push", 3, |x| [1.0, 0.0, 0.0]), stratum: ["c"] }, #{ field: field("side", 3, |x| [0.0, 1.0, 0.0]), stratum: [] }], switches: [field("lift", 3, |x| [0.0, 0.0, 1.0])] });
// A ball held by one Puma's fingertip.
let hc = cell("hand");
let hp = hc.robot("hp", "robots/puma560.urdf", #{ base: at(0.55, 0.0, 0.0).rpy(0.0, 0.0, PI) });
let hball = hc.object("hball", sphere(0.08), at(0.0, 0.0, 0.3));
let hand = hc.hand("hball", #{ radius: 0.08, fingers: [#{ robot: "hp", link: "flange", home: [1.0, 0.0, 0.3], approach: [-1.0, 0.0, 0.0] }] });
let q_hand = hand.grasp(hc.default_config());
let ball_gait = hand.gait(#{ axis: [0.0, 0.0, 1.0], angle: 0.2 });
let gait_run = hc.gaiting(hand, q_hand, sim(#{ rate: 100.0 }), #{ axis: [0.0, 0.0, 1.0], angle: 0.2 });
let gait_plan = hand.plan(q_hand, #{ axis: [0.0, 0.0, 1.0], angle: 0.2 });
let check_report = strat.check([0.0, 0.0, 0.0], #{});
let broll = hand.roll([0.0, 0.0, 1.0], ["hp"]);
let bsystem = hand.system([0.0, 0.0, 1.0]);
// Camera-space manipulation on the same ball: three cameras, cues on the wrist and ball.
for k in 0..4 {
    let a = k * PI / 2;
    hp.cue(`w${k}`, "link6", [0.03 * cos(a), 0.03 * sin(a), 0.038 + 0.005 * k], #{ normal: [cos(a), sin(a), 0.0] });
    hp.cue(`d${k}`, "link6", [0.03 * cos(a + 0.7), 0.03 * sin(a + 0.7), 0.05], #{ unique: false, normal: [cos(a + 0.7), sin(a + 0.7), 0.0] });
}
for j in 0..8 {
    let az = j * PI / 4;
    let d = [0.8 * cos(az), 0.8 * sin(az), 0.6];
    hball.cue(`b${j}`, [0.08 * d[0], 0.08 * d[1], 0.08 * d[2]], #{ normal: d });
}
let csm_cam = hc.csm_camera("wall_a", #{ width: 1280, height: 1024, fx: 2500.0, distance: 3.0, pose: at(1.9605, -2.3364, 1.1).rpy(-1.827313, 0.0, 0.698132) });
hc.csm_camera("wall_b", #{ width: 1280, height: 1024, fx: 2500.0, distance: 3.0, pose: at(1.9605, 2.3364, 1.1).rpy(-1.827313, 0.0, 2.443461) });
hc.csm_camera("ceiling", #{ width: 1280, height: 1024, fx: 2500.0, distance: 1.5, pose: at(0.3, 0.0, 1.8).rpy(-2.944197, 0.0, PI / 2) });
let csm_samples = hc.csm_samples("hp", [q_hand], sim(#{ rate: 100.0 }));
let csm_fit = csm_cam.estimate([#{ point: [0.0, 0.0, 0.0], pixel: [1.0, 2.0] }, #{ point: [1.0, 0.0, 0.0], pixel: [3.0, 2.5] }, #{ point: [0.0, 1.0, 0.0], pixel: [1.2, 4.0] }, #{ point: [0.0, 0.0, 1.0], pixel: [0.5, 2.0] }, #{ point: [1.0, 1.0, 1.0], pixel: [2.5, 4.5] }]);
let csm_run = hc.csm_approach(hand, "hp", q_hand, sim(#{ rate: 100.0 }), #{ samples: 2, frames: 1, stops: [0.02, 0.0], start_gap: 0.05, speed: 0.2 });
// Eye-vergence: the Panda with its stereo head, the marker moving, a short run.
let vc = cell("vergence");
let vp = vc.robot("vp", "robots/panda_stereo.urdf");
let vq = vp.config([0.0, -0.3, 0.0, -2.0, 0.0, 1.7, 0.785, 0.0, 0.0, 0.0, 0.0]);
let vmarker = marker();
vmarker.moves(|t| at(0.45, 0.1 * cos(t), 0.0));
let vtracker = pose_tracker(#{ population: 20, elites: 2, average: 2 });
let vrun = vc.eye_vergence(vp, vmarker, vtracker, #{ start: vq, relation: at(0.0, 0.0, 0.595).rpy(PI, 0.0, PI / 2), duration: 0.3 });
"#;

/// A type the generator knows how to make values of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
enum Ty {
    Num,
    Int,
    Str,
    Array,
    Map,
    Fn,
    Bool,
    Unit,
    Custom(&'static str),
}

/// Values of the preamble, by type. `Ros2` has none on purpose: a call that takes one
/// (`cell.execute(plan, rules, ros2(...))`) opens a DDS participant, whose discovery would
/// multicast on the machine's network; those calls are left out, and `ros2(...)` itself,
/// which only checks its options, is fuzzed.
const TYPED: &[(&str, &[&str])] = &[
    ("Cell", &["cell", "empty", "mob", "hc", "vc"]),
    ("Robot", &["ur5", "mm", "vp"]),
    ("Object", &["cube"]),
    ("Obstacle", &["table", "wall"]),
    ("Gripper", &["gripper"]),
    ("Handle", &["handle", "hole"]),
    ("Graph", &["graph"]),
    ("GraphBuilder", &["builder"]),
    ("Problem", &["problem", "tour"]),
    ("Plan", &["plan", "gait_plan"]),
    ("Rules", &["rules_default", "rules_open", "rules_tasks"]),
    ("Sim", &["sim_perfect", "sim_faulty", "sim_slow"]),
    ("Run", &["run"]),
    (
        "Config",
        &[
            "q_start",
            "q_goal",
            "q_zero",
            "q_mob",
            "run.final_q",
            "q_hand",
            "vq",
        ],
    ),
    ("Pose", &["pose", "far", "tiny", "identity()"]),
    ("Shape", &["shape", "ball", "rod"]),
    ("Matrix", &["m2", "m_wide"]),
    ("Task", &["task_nan", "task_huge", "task_pose"]),
    ("Jet", &["jet"]),
    ("Field", &["fld", "broll"]),
    ("System", &["probe"]),
    ("StratifiedSystem", &["strat", "bsystem"]),
    ("Gait", &["sgait"]),
    ("Hand", &["hand"]),
    ("BallGait", &["ball_gait"]),
    ("GaitRun", &["gait_run"]),
    ("CheckReport", &["check_report"]),
    ("CsmCamera", &["csm_cam"]),
    ("ViewEstimate", &["csm_fit"]),
    ("Approach", &["csm_run"]),
    ("Marker", &["vmarker"]),
    ("PoseTracker", &["vtracker"]),
    ("VergenceRun", &["vrun"]),
];

const NUMBERS: &[&str] = &[
    "0",
    "-1",
    "1",
    "7",
    "0.5",
    "-0.0",
    "1.0e308",
    "-1.0e308",
    "1.0e-320",
    "-1.0e-320",
    "(0.0 / 0.0)",
    "(1.0 / 0.0)",
    "(-1.0 / 0.0)",
    "parse_float(\"NaN\")",
    "3.3",
    "PI",
    "1.0e9",
    "86400.0",
    "86400.5",
    "9007199254740993",
    "0.001",
    "60",
    "10000",
];
const INTS: &[&str] = &[
    "0",
    "-1",
    "1",
    "7",
    "1000000000",
    "9223372036854775807",
    "(-9223372036854775807 - 1)",
];

/// Strings: names the cell has, names it has not, file names, junk.
fn strings() -> Vec<String> {
    let mut v: Vec<String> = [
        "",
        "ghost",
        "ur5",
        "box",
        "table",
        "wall",
        "gripper",
        "handle",
        "ur5/gripper",
        "box/handle",
        "wall/hole",
        "wrist_3_link",
        "ur5/wrist_3_link",
        "gripper_frame",
        "ur5/shoulder_pan_joint",
        "shoulder_pan_joint",
        "box/root_joint/x",
        "box/root_joint/qw",
        "free",
        "world",
        "local",
        "local_world_aligned",
        "qp",
        "nullspace",
        "clarabel",
        "abort",
        "hand_back",
        "posture",
        "base",
        "robots/ur5_gripper.urdf",
        "robots/hpp/box.urdf",
        "robots/ur5_gripper.srdf",
        "plan.json",
        "out.mcap",
        "x.rrd",
        "../x.json",
        "/etc/passwd",
        "/",
        ".",
        "..",
        "robots",
        "a\u{0}b",
        "é∞√",
        "tool",
        "Loop | f",
        "mm/root_joint/x",
        "bad task",
        "huge task",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    v.push("x".repeat(100_000));
    v.push("../".repeat(300) + "etc/passwd");
    v
}

const MAP_KEYS: &[&str] = &[
    "seed",
    "timeout",
    "max_iterations",
    "optimize",
    "shortcuts",
    "acceleration",
    "servo",
    "servo_gain",
    "posture_gain",
    "system_gain",
    "tasks",
    "overrides",
    "joint_limits",
    "base_error",
    "joint_offsets",
    "origin_errors",
    "slip",
    "camera_noise_px",
    "latency",
    "camera_rate",
    "drop_rate",
    "link_lost_at",
    "occlusion",
    "rate",
    "threshold",
    "dwell",
    "settle",
    "solver",
    "on_failure",
    "watchdog",
    "record",
    "rerun",
    "clearance",
    "approach",
    "mask",
    "free_rotation",
    "base",
    "mobile",
    "srdf",
    "packages",
    "fx",
    "fy",
    "cx",
    "cy",
    "width",
    "height",
    "gain",
    "camera",
    "grippers",
    "handles",
    "forbid",
    "forbid_together",
    "mu0",
    "sigma0",
    "lower",
    "upper",
    "jacobian",
    "target",
    "value",
    "ur5",
    "box",
    "mm",
    "x",
    "ghost",
];

/// A random value expression of type `ty` (or of any type for `None`), `depth` bounding
/// the nesting of arrays and maps.
fn value(rng: &mut ChaCha8Rng, ty: Option<Ty>, depth: u32, strs: &[String]) -> String {
    let ty = ty.unwrap_or_else(|| {
        *pick(
            rng,
            &[
                Ty::Num,
                Ty::Num,
                Ty::Int,
                Ty::Str,
                Ty::Array,
                Ty::Array,
                Ty::Map,
                Ty::Fn,
                Ty::Bool,
                Ty::Unit,
                Ty::Custom(""),
            ],
        )
    });
    match ty {
        Ty::Num => {
            if rng.random_bool(0.3) {
                format!("{:?}", rng.random_range(-2.0..2.0f64))
            } else {
                pick(rng, NUMBERS).to_string()
            }
        }
        Ty::Int => pick(rng, INTS).to_string(),
        Ty::Str => rhai_str(pick::<String>(rng, strs)),
        Ty::Bool => pick(rng, &["true", "false"]).to_string(),
        Ty::Unit => "()".into(),
        Ty::Fn => pick(
            rng,
            &[
                "|q| #{ value: [0.0], jacobian: [nv_zeros] }",
                "|q| #{ value: [parse_float(\"NaN\")], jacobian: [nv_zeros] }",
                "|q| #{ value: [1.0, 2.0], jacobian: [[1.0]] }",
                "|q| 1",
                "|q| q",
                "|q| { throw \"from the closure\"; }",
                "|q| { let x = 0; loop { x += 1; } }",
                "|q| #{ value: [q.len], jacobian: m2 }",
                "|| 1",
                "|a, b| a",
                "Fn(\"ghost\")",
            ],
        )
        .to_string(),
        Ty::Custom("") => {
            let (_, vals) = pick(rng, TYPED);
            pick(rng, vals).to_string()
        }
        Ty::Custom(name) => match TYPED.iter().find(|(n, _)| *n == name) {
            Some((_, vals)) => pick(rng, vals).to_string(),
            None => "()".into(),
        },
        Ty::Array => {
            if depth == 0 || rng.random_bool(0.5) {
                pick(
                    rng,
                    &[
                        "[]",
                        "[1.0e308]",
                        "[parse_float(\"NaN\")]",
                        "home",
                        "[0.0, 0.0, 0.0]",
                        "[1.0, 0.0, 0.0]",
                        "[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
                        "[1.0e308, 1.0e308, 1.0e308, 1.0e308, 1.0e308, 1.0e308]",
                        "[1, \"x\"]",
                        "[[1.0, 0.0], [0.0, 1.0]]",
                        "[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]",
                        "[[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]",
                        "[[1.0e308, 0.0, 0.0], [0.0, 1.0e308, 0.0], [-1.0e308, -1.0e308, 0.0]]",
                        "[#{ jacobian: [[1.0, 0.0]], target: [1.0e308] }]",
                        "[#{ jacobian: [[parse_float(\"NaN\"), 0.0]], target: [0.0] }]",
                        "[#{ jacobian: [[1.0, 0.0]], lower: [1.0], upper: [-1.0] }, #{ jacobian: [[0.0, 1.0]], target: [0.5] }]",
                        "[#{ jacobian: m2, target: [1.0, 1.0] }, #{ jacobian: [[1.0, 1.0]], lower: [-1.0e308], upper: [1.0e308] }]",
                        "[#{ jacobian: [], target: [] }]",
                        "[\"free\", \"wall/hole\"]",
                        "[\"ghost\"]",
                        "[[\"ur5/gripper\", \"box/handle\"]]",
                        "[task_nan, task_pose]",
                        "[true, false, true, false, true, false]",
                        "{ let a = []; a.pad(1000, 1.0); a }",
                        "{ let r = []; r.pad(200, 1.0); let m = []; m.pad(200, r); m }",
                        "{ let a = []; a.pad(6, parse_float(\"NaN\")); a }",
                        "[[]]",
                        "[q_start, q_goal]",
                    ],
                )
                .to_string()
            } else {
                let n = rng.random_range(0..=7);
                let elem = if rng.random_bool(0.6) {
                    Some(Ty::Num)
                } else {
                    None
                };
                let items: Vec<String> =
                    (0..n).map(|_| value(rng, elem, depth - 1, strs)).collect();
                format!("[{}]", items.join(", "))
            }
        }
        Ty::Map => {
            if depth == 0 || rng.random_bool(0.3) {
                pick(
                    rng,
                    &[
                        "#{}",
                        "#{ x: 1.0e308 }",
                        "#{ ur5: home, box: pose }",
                        "#{ ur5: home }",
                        "#{ box: far }",
                        "#{ ur5: #{ shoulder_pan_joint: 1.0e308 } }",
                        "#{ fx: 1000.0, width: 1280, height: 960 }",
                        "#{ fx: 1.0e308, width: 16384, height: 16384 }",
                        "#{ fx: 1.0e-320, width: 1, height: 1, cx: -1.0e308 }",
                        "#{ grippers: [\"ur5/gripper\"], handles: [\"box/handle\"] }",
                        "#{ forbid: [[\"ur5/gripper\", \"box/handle\"]] }",
                        "#{ forbid_together: [[[\"ur5/gripper\", \"box/handle\"], [\"ur5/gripper\", \"wall/hole\"]]] }",
                        "#{ servo: false, tasks: [task_nan], overrides: overrides }",
                        "#{ mask: [true, true, true, true, true, true], free_rotation: true }",
                        "#{ record: \"run.mcap\" }",
                        "#{ packages: #{ pkg: \"robots\" } }",
                        "#{ srdf: \"robots/ur5_gripper.srdf\" }",
                        "#{ mobile: true, base: far }",
                        "#{ joint_offsets: #{ \"ur5/shoulder_pan_joint\": 1.0 } }",
                        "#{ origin_errors: #{ \"ur5/shoulder_pan_joint\": at(1.0, 1.0, 1.0) } }",
                    ],
                )
                .to_string()
            } else {
                let n = rng.random_range(1..=4);
                let mut keys: Vec<&str> = (0..n).map(|_| *pick(rng, MAP_KEYS)).collect();
                keys.sort_unstable();
                keys.dedup();
                let entries: Vec<String> = keys
                    .into_iter()
                    .map(|k| format!("{k}: {}", value(rng, None, depth - 1, strs)))
                    .collect();
                format!("#{{ {} }}", entries.join(", "))
            }
        }
    }
}

/// One registered function, as the generator calls it.
#[derive(Debug, Clone)]
struct Callee {
    /// The registered signature (`fk(_: &mut Robot, _: string, _: Config) -> ...`).
    signature: String,
    name: String,
    /// Per parameter, the types that fit it (more than one for a `Dynamic`).
    params: Vec<Vec<Ty>>,
    /// How it is written: a method, a property, an operator or a function.
    form: Form,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Form {
    Function,
    Method,
    Property,
    Operator,
}

fn ty_of(name: &str) -> Option<Ty> {
    let name = name.trim().trim_start_matches("&mut ").trim();
    Some(match name {
        "string" | "&str" | "ImmutableString" => Ty::Str,
        "array" => Ty::Array,
        "map" => Ty::Map,
        "i64" | "int" => Ty::Int,
        "f64" | "float" | "number" => Ty::Num,
        "bool" => Ty::Bool,
        "Fn" | "closure" => Ty::Fn,
        "types::dynamic::Dynamic" | "Dynamic" => return None,
        other => Ty::Custom(TYPED.iter().find(|(n, _)| *n == other)?.0),
    })
}

/// Every registered function, with the parameter types its docs give where the
/// registration only says `Dynamic`.
fn callees(s: &Session) -> Vec<Callee> {
    let mut out = Vec::new();
    for sig in s.engine.gen_fn_signatures(false) {
        let open = sig.find('(').unwrap();
        let name = sig[..open].to_string();
        let close = sig.find(')').unwrap();
        let inner = &sig[open + 1..close];
        let raw: Vec<&str> = if inner.trim().is_empty() {
            Vec::new()
        } else {
            inner
                .split(", _: ")
                .map(|p| p.trim_start_matches("_: "))
                .collect()
        };
        let docs: Vec<_> = s
            .docs
            .iter()
            .filter(|d| d.name == name && d.arity.unwrap_or(1) == raw.len())
            .collect();
        let form = match docs.first() {
            _ if name.starts_with("get$") => Form::Property,
            _ if !name.chars().next().unwrap().is_alphabetic() => Form::Operator,
            Some(d) if d.signature.split('(').next().unwrap().contains('.') => Form::Method,
            Some(_) => Form::Function,
            None if raw.first().is_some_and(|p| p.starts_with("&mut")) => Form::Method,
            None => Form::Function,
        };
        let params = raw
            .iter()
            .enumerate()
            .map(|(k, p)| match ty_of(p) {
                Some(t) => vec![t],
                None => {
                    let mut v: Vec<Ty> = docs
                        .iter()
                        .filter_map(|d| d.params.get(k).and_then(|t| ty_of(t)))
                        .collect();
                    if v.is_empty() {
                        v.push(Ty::Num);
                    }
                    v.sort();
                    v.dedup();
                    v
                }
            })
            .collect();
        out.push(Callee {
            signature: sig.clone(),
            name,
            params,
            form,
        });
    }
    out
}

/// The text of one call of `c` with the arguments `a0`, `a1`, ...
fn call_text(c: &Callee) -> String {
    let args: Vec<String> = (0..c.params.len()).map(|k| format!("a{k}")).collect();
    match c.form {
        Form::Property => format!("a0.{}", c.name.trim_start_matches("get$")),
        Form::Operator => format!("a0 {} a1", c.name),
        Form::Method => format!("a0.{}({})", c.name, args[1..].join(", ")),
        Form::Function => format!("{}({})", c.name, args.join(", ")),
    }
}

/// Options given to the solver are given a short timeout, and those of an eye-vergence
/// experiment a short duration, whatever else they say, so that no case runs for long.
fn bounded(c: &Callee, k: usize, expr: String) -> String {
    if matches!(c.name.as_str(), "solve" | "try_solve") && k == 1 {
        format!("{{ let m = {expr}; if type_of(m) == \"map\" {{ m.timeout = 0.25; }} m }}")
    } else if c.name == "eye_vergence" && k == 4 {
        format!("{{ let m = {expr}; if type_of(m) == \"map\" {{ m.duration = 0.2; }} m }}")
    } else {
        expr
    }
}

/// Whether a result's text holds a NaN (as a word: `NaN`, `nan`).
fn has_nan(text: &str) -> bool {
    // Error messages quoted in a result (a run's status) may name the NaN they refused.
    let text = text.replace("got NaN", "");
    text.split(|c: char| !c.is_ascii_alphanumeric())
        .any(|w| w == "NaN" || w == "nan")
}

fn has_inf(text: &str) -> bool {
    text.split(|c: char| !c.is_ascii_alphanumeric())
        .any(|w| w == "inf" || w == "Infinity" || w == "infinity")
}

/// A NaN anywhere in a result value (floats, arrays, maps).
fn dynamic_nan(d: &Dynamic) -> bool {
    first_bad(d, &|f| f.is_nan()).is_some()
}

/// Where in a result value (floats, arrays, maps) the first float `bad` holds for is.
fn first_bad(d: &Dynamic, bad: &dyn Fn(f64) -> bool) -> Option<String> {
    if let Some(f) = d.clone().try_cast::<f64>() {
        return bad(f).then(|| format!("= {f}"));
    }
    if let Some(a) = d.read_lock::<rhai::Array>() {
        return a
            .iter()
            .enumerate()
            .find_map(|(k, x)| first_bad(x, bad).map(|w| format!("[{k}]{w}")));
    }
    if let Some(m) = d.read_lock::<rhai::Map>() {
        return m
            .iter()
            .find_map(|(k, x)| first_bad(x, bad).map(|w| format!(".{k}{w}")));
    }
    None
}

/// Cases run in one session before a fresh one (the calls change the cell as they go).
const SESSION_CASES: usize = 100;

fn script_session(dir: &Path) -> Session {
    // The cases may have saved a plan over a robot's file (`plan.save("robots/...")` is
    // allowed): each session starts from fresh copies.
    copy_robots(dir);
    let mut s = Session::new(SessionOptions {
        script_dir: dir.to_path_buf(),
        capture_output: true,
        limits: Some(Limits {
            max_operations: 2_000_000,
            ..Default::default()
        }),
        ..Default::default()
    });
    if let Err(d) = s.eval("preamble.rhai", PREAMBLE) {
        panic!("the preamble fails: {}", d.render(PREAMBLE));
    }
    s
}

#[test]
fn fuzz_script_calls_over_every_signature() {
    let started = Instant::now();
    let n = cases(8000);
    let report = watched("script", Duration::from_secs(60), move |case| {
        let dir = scratch("script");
        let strs = strings();
        let mut report = Report::default();
        let mut s = script_session(&dir);
        let all = callees(&s);
        assert!(all.len() > 100, "{} registered functions", all.len());
        // Calls that reached each function: every argument of a fitting type, and the
        // engine found the function (the call may still fail, as it should for a bad value).
        let mut reached: BTreeMap<String, usize> =
            all.iter().map(|c| (c.signature.clone(), 0)).collect();
        let mut history: Vec<String> = Vec::new();
        let total = n.max(all.len());
        for i in 0..total {
            if only().is_some_and(|o| i > o || i < o - o % SESSION_CASES) {
                continue;
            }
            if i % SESSION_CASES == 0 && i > 0 {
                s = script_session(&dir);
                history.clear();
            }
            let mut rng = case_rng(2, i);
            // The first pass calls each function once with fitting types; then at random.
            let c = if i < all.len() {
                &all[i]
            } else {
                pick(&mut rng, &all)
            };
            let fitting = i < all.len() || rng.random_bool(0.7);
            let mut all_fit = true;
            let mut lets = String::new();
            for (k, tys) in c.params.iter().enumerate() {
                let right = fitting || rng.random_bool(0.8);
                all_fit &= right;
                let ty = if right {
                    Some(*pick(&mut rng, tys))
                } else {
                    None
                };
                let v = bounded(c, k, value(&mut rng, ty, 2, &strs));
                lets.push_str(&format!("    let a{k} = {v};\n"));
            }
            let src = format!(
                "{{\n{lets}    let r = {};\n    [r, `${{r}}`]\n}}\n",
                call_text(c)
            );
            case(i, &|| format!("{}\n{src}", c.signature));
            history.push(src.clone());
            let t = Instant::now();
            let out = catch_unwind(AssertUnwindSafe(|| s.eval("case.rhai", &src)));
            let took = t.elapsed();
            report.cases += 1;
            report.timed(took, || {
                format!("case {i}: {}\n{}", c.signature, elide(&src))
            });
            let repro = || {
                format!(
                    "PREAMBLE, then the cases of this session:\n{}",
                    history.join("")
                )
            };
            if took > Duration::from_secs(10) {
                report.fail("script", i, &format!("took {took:?}"), &repro());
            }
            match out {
                Err(p) => {
                    report.fail(
                        "script",
                        i,
                        &format!("`{}` panicked: {}", c.signature, panic_text(&*p)),
                        &repro(),
                    );
                    s = script_session(&dir);
                    history.clear();
                }
                Ok(Ok(v)) => {
                    report.count("ok");
                    if all_fit {
                        *reached.get_mut(&c.signature).unwrap() += 1;
                    }
                    let mut v = v.into_array().unwrap_or_default();
                    let text = v.pop().map(|t| t.to_string()).unwrap_or_default();
                    let value = v.pop().unwrap_or_default();
                    // `fmt` prints what it is given: a NaN in (a missing figure) is `NaN`
                    // out, by design; every other function must not make one.
                    if all_fit && c.name != "fmt" && (dynamic_nan(&value) || has_nan(&text)) {
                        report.fail(
                            "script",
                            i,
                            &format!("`{}` returned a NaN: {text}", c.signature),
                            &repro(),
                        );
                    }
                    if all_fit && has_inf(&text) {
                        report.count("ok with an infinity");
                        report.example(
                            "ok with an infinity",
                            &format!(
                                "{} -> {text} ({})",
                                call_text(c),
                                lets.split_whitespace().collect::<Vec<_>>().join(" ")
                            ),
                        );
                    }
                }
                Ok(Err(d)) => {
                    let not_found = d
                        .help
                        .as_deref()
                        .is_some_and(|h| h.contains("no function matches"));
                    if all_fit && !not_found {
                        *reached.get_mut(&c.signature).unwrap() += 1;
                    }
                    let kind = match (all_fit, not_found) {
                        (_, true) => "refused: no function for these types",
                        (true, false) => "refused: fitting types",
                        (false, false) => "refused: other types",
                    };
                    report.count(kind);
                    report.example(kind, &d.message);
                    if d.message.trim().is_empty() {
                        report.fail("script", i, "an error with no message", &repro());
                    }
                }
            }
        }
        let never: Vec<&String> = reached
            .iter()
            .filter(|(_, n)| **n == 0)
            .map(|(s, _)| s)
            .collect();
        if !never.is_empty() && only().is_none() {
            report.fail(
                "script",
                total,
                &format!(
                    "{} registered function(s) never reached with fitting arguments",
                    never.len()
                ),
                &format!("{never:#?}"),
            );
        }
        report
            .counts
            .insert("registered functions".into(), all.len());
        // Nothing the cases wrote may leave the scratch folder (the sandbox generator
        // tests that in depth); clean up.
        let _ = std::fs::remove_dir_all(&dir);
        report
    });
    report.finish("script", started);
}

// ---------------------------------------------------------------------------------------
// 3. Plan-file corruption.
// ---------------------------------------------------------------------------------------

/// Paths to every node of a JSON tree.
fn json_paths(v: &Value, at: &mut Vec<PathStep>, out: &mut Vec<Vec<PathStep>>) {
    out.push(at.clone());
    match v {
        Value::Array(a) => {
            for (k, x) in a.iter().enumerate() {
                at.push(PathStep::Index(k));
                json_paths(x, at, out);
                at.pop();
            }
        }
        Value::Object(m) => {
            for (k, x) in m {
                at.push(PathStep::Key(k.clone()));
                json_paths(x, at, out);
                at.pop();
            }
        }
        _ => {}
    }
}

#[derive(Debug, Clone)]
enum PathStep {
    Key(String),
    Index(usize),
}

fn node_ref<'a>(v: &'a Value, path: &[PathStep]) -> Option<&'a Value> {
    let mut cur = v;
    for step in path {
        cur = match (step, cur) {
            (PathStep::Key(k), Value::Object(m)) => m.get(k)?,
            (PathStep::Index(i), Value::Array(a)) => a.get(*i)?,
            _ => return None,
        };
    }
    Some(cur)
}

fn node<'a>(v: &'a mut Value, path: &[PathStep]) -> Option<&'a mut Value> {
    let mut cur = v;
    for step in path {
        cur = match (step, cur) {
            (PathStep::Key(k), Value::Object(m)) => m.get_mut(k)?,
            (PathStep::Index(i), Value::Array(a)) => a.get_mut(*i)?,
            _ => return None,
        };
    }
    Some(cur)
}

/// Numbers JSON can hold that are extreme for a plan.
fn extreme_json(rng: &mut ChaCha8Rng) -> Value {
    let n: &[Value] = &[
        serde_json::json!(1e308),
        serde_json::json!(-1e308),
        serde_json::json!(0.0),
        serde_json::json!(-0.0),
        serde_json::json!(-1),
        serde_json::json!(1e-320),
        serde_json::json!(u64::MAX),
        serde_json::json!(i64::MIN),
        serde_json::json!(0.5),
        serde_json::json!(1e20),
        serde_json::json!(86400.0),
        serde_json::json!(86401.0),
        serde_json::json!(1.0000001),
        serde_json::json!(2),
        Value::Null,
        serde_json::json!("x"),
        serde_json::json!(true),
        serde_json::json!([]),
        serde_json::json!({}),
    ];
    pick(rng, n).clone()
}

/// One structural mutation of the plan's JSON; what it did.
fn mutate_json(rng: &mut ChaCha8Rng, v: &mut Value, strings: &[String]) -> String {
    let mut paths = Vec::new();
    json_paths(v, &mut Vec::new(), &mut paths);
    let numbers: Vec<&Vec<PathStep>> = paths
        .iter()
        .filter(|p| node_ref(v, p).is_some_and(|n| n.is_number()))
        .collect();
    let kind = rng.random_range(0..9);
    let path = if kind < 3 && !numbers.is_empty() {
        (*pick(rng, &numbers)).clone()
    } else {
        pick(rng, &paths).clone()
    };
    let at = format!("{path:?}");
    match kind {
        0..=2 => {
            let by = extreme_json(rng);
            let s = by.to_string();
            if let Some(n) = node(v, &path) {
                *n = by;
            }
            format!("{at} = {s}")
        }
        3 => {
            // Delete the node from its parent.
            let Some((last, parent)) = path.split_last() else {
                return "the root kept".into();
            };
            match (node(v, parent), last) {
                (Some(Value::Object(m)), PathStep::Key(k)) => {
                    m.remove(k);
                }
                (Some(Value::Array(a)), PathStep::Index(i)) if *i < a.len() => {
                    a.remove(*i);
                }
                _ => {}
            }
            format!("{at} deleted")
        }
        4 => {
            let Some(n) = node(v, &path) else {
                return "no node".into();
            };
            match n {
                Value::Array(a) if !a.is_empty() => {
                    let how = rng.random_range(0..5);
                    match how {
                        0 => {
                            for k in (1..a.len()).rev() {
                                let j = rng.random_range(0..=k);
                                a.swap(k, j);
                            }
                        }
                        1 => a.truncate(rng.random_range(0..a.len())),
                        2 => a.reverse(),
                        3 => {
                            let x = a[rng.random_range(0..a.len())].clone();
                            a.insert(rng.random_range(0..=a.len()), x);
                        }
                        _ => a.clear(),
                    }
                    format!("{at}: array change {how}")
                }
                Value::String(s) => {
                    *s = pick(rng, strings).clone();
                    format!("{at} = {s:?}")
                }
                other => {
                    *other = extreme_json(rng);
                    format!("{at} = {other}")
                }
            }
        }
        5 => {
            // Swap two nodes' values.
            let other = pick(rng, &paths).clone();
            let (Some(a), Some(b)) = (node_ref(v, &path).cloned(), node_ref(v, &other).cloned())
            else {
                return "no nodes".into();
            };
            if let Some(n) = node(v, &path) {
                *n = b;
            }
            if let Some(n) = node(v, &other) {
                *n = a;
            }
            format!("{at} swapped with {other:?}")
        }
        6 => {
            // A small change to a number: a waypoint nudged past a limit, a time reordered.
            let Some(n) = node(v, &path).filter(|n| n.is_number()) else {
                return "no number".into();
            };
            let x = n.as_f64().unwrap_or(0.0);
            let d = *pick(rng, &[1e-12, 1e-9, 1e-6, 0.01, 1.0, 10.0, -1.0, -1e-9]);
            *n = serde_json::json!(x + d);
            format!("{at} += {d}")
        }
        7 => {
            let Some(n) = node(v, &path) else {
                return "no node".into();
            };
            // Many copies of a leaf, a few of a subtree: the file stays a few MB at most.
            let times = if n.is_array() || n.is_object() {
                *pick(rng, &[2usize, 3])
            } else {
                *pick(rng, &[2usize, 100, 2000])
            };
            let big = Value::Array(vec![n.clone(); times]);
            *n = big;
            format!("{at} repeated in an array")
        }
        _ => {
            if let Some(Value::Object(m)) = node(v, &path) {
                m.insert("extra".into(), extreme_json(rng));
                return format!("{at}: a field added");
            }
            "nothing".into()
        }
    }
}

/// One corruption of the text itself.
fn mutate_text(rng: &mut ChaCha8Rng, bytes: &mut Vec<u8>) -> String {
    match rng.random_range(0..5) {
        0 => {
            let text = String::from_utf8_lossy(bytes).to_string();
            let nums: Vec<(usize, usize)> = {
                let b = text.as_bytes();
                let mut v = Vec::new();
                let mut i = 0;
                while i < b.len() {
                    if b[i].is_ascii_digit()
                        || (b[i] == b'-' && i + 1 < b.len() && b[i + 1].is_ascii_digit())
                    {
                        let s = i;
                        while i < b.len() && (b[i].is_ascii_digit() || b"-+.eE".contains(&b[i])) {
                            i += 1;
                        }
                        v.push((s, i));
                    } else {
                        i += 1;
                    }
                }
                v
            };
            if nums.is_empty() {
                return "no number".into();
            }
            let (s, e) = *pick(rng, &nums);
            let by = *pick(
                rng,
                &[
                    "NaN",
                    "Infinity",
                    "-Infinity",
                    "1e999",
                    "-1e999",
                    "1e-400",
                    "1e",
                    "--1",
                    "0x1",
                    "nan",
                    "1.5.5",
                ],
            );
            bytes.splice(s..e, by.bytes());
            format!("text: number at byte {s} -> {by}")
        }
        1 => {
            if bytes.is_empty() {
                return "empty".into();
            }
            let at = rng.random_range(0..bytes.len());
            let bit = rng.random_range(0..8);
            bytes[at] ^= 1 << bit;
            format!("text: bit {bit} of byte {at} flipped")
        }
        2 => {
            let cut = rng.random_range(0..=bytes.len());
            bytes.truncate(cut);
            format!("text: truncated at byte {cut}")
        }
        3 => {
            // A duplicated field: the first `"name":` repeated with another value.
            let text = String::from_utf8_lossy(bytes).to_string();
            let keys: Vec<usize> = text.match_indices("\":").map(|(i, _)| i).collect();
            if keys.is_empty() {
                return "no field".into();
            }
            let k = *pick(rng, &keys);
            let start = text[..k].rfind('"').unwrap_or(0);
            let name = &text[start..k + 2];
            let insert = format!("{name} 1e308, ");
            let at = start;
            bytes.splice(at..at, insert.bytes());
            format!("text: field {name} duplicated")
        }
        _ => {
            let at = rng.random_range(0..=bytes.len());
            let junk = *pick(
                rng,
                &[
                    "\u{0}", "\u{feff}", "\\", "\"", "{", "]", ",", "é", "\u{fffd}",
                ],
            );
            bytes.splice(at..at, junk.bytes());
            format!("text: {junk:?} inserted at byte {at}")
        }
    }
}

#[test]
fn fuzz_plan_file_corruption() {
    let started = Instant::now();
    let n = cases(8000);
    let report = watched("plan", Duration::from_secs(60), move |case| {
        let dir = scratch("plan");
        copy_robots(&dir);
        let new_session = || {
            let mut s = Session::new(SessionOptions {
                script_dir: dir.clone(),
                capture_output: true,
                limits: Some(Limits {
                    max_operations: 2_000_000,
                    ..Default::default()
                }),
                ..Default::default()
            });
            let src = std::fs::read_to_string(file("scripts/pick_and_place.rhai")).unwrap();
            if let Err(d) = s.eval("pick_and_place.rhai", &src) {
                panic!("{}", d.render(&src));
            }
            s
        };
        let mut s = new_session();
        let _ = s.eval("save.rhai", "plan.save(\"original.json\")").unwrap();
        let original = std::fs::read_to_string(dir.join("original.json")).unwrap();
        let json: Value = serde_json::from_str(&original).unwrap();
        let mut strings: Vec<String> = Vec::new();
        {
            let mut paths = Vec::new();
            json_paths(&json, &mut Vec::new(), &mut paths);
            for p in &paths {
                if let Some(Value::String(x)) = node_ref(&json, p) {
                    strings.push(x.clone());
                }
            }
        }
        strings.extend(["".into(), "ghost".into(), "x".repeat(10_000), "é∞".into()]);
        let mut report = Report::default();
        let mut executed = 0;
        for i in 0..n {
            if !runs(i) {
                continue;
            }
            let mut rng = case_rng(3, i);
            let mut v = json.clone();
            let mut done = Vec::new();
            for _ in 0..rng.random_range(1..=3) {
                done.push(mutate_json(&mut rng, &mut v, &strings));
            }
            let mut bytes = serde_json::to_vec(&v).unwrap();
            if rng.random_bool(0.25) {
                done.push(mutate_text(&mut rng, &mut bytes));
            }
            std::fs::write(dir.join("case.json"), &bytes).unwrap();
            // Loaded plans are sampled; a few of them are run too.
            let execute = executed < 60 && rng.random_bool(0.3);
            let src = format!(
                r#"let p = cell.load_plan("case.json");
let d = p.duration;
let out = [d, p.planning_time, `${{p}}`, `${{p.segments}}`];
for k in 0..=8 {{ out.push(p.at(d * k.to_float() / 8.0).to_array()); }}
{}
out"#,
                if execute {
                    "let r = cell.execute(p, rules(#{ servo: false }), sim()); out.push(r.duration); out.push(r.final_q.to_array()); out.push(`${r}`);"
                } else {
                    ""
                }
            );
            case(i, &|| {
                format!("{}\n{}", done.join("; "), String::from_utf8_lossy(&bytes))
            });
            let t = Instant::now();
            let out = catch_unwind(AssertUnwindSafe(|| s.eval("load.rhai", &src)));
            let took = t.elapsed();
            report.cases += 1;
            report.timed(took, || done.join("; "));
            let input = || format!("{}\n{}", done.join("; "), String::from_utf8_lossy(&bytes));
            if took > Duration::from_secs(10) {
                report.fail("plan", i, &format!("took {took:?}"), &input());
            }
            match out {
                Err(p) => {
                    report.fail(
                        "plan",
                        i,
                        &format!("panicked: {}", panic_text(&*p)),
                        &input(),
                    );
                    s = new_session();
                }
                Ok(Err(d)) => {
                    report.count("refused");
                    report.example("refused", &d.message);
                    if d.message.trim().is_empty() {
                        report.fail("plan", i, "an error with no message", &input());
                    }
                }
                Ok(Ok(out)) => {
                    report.count(if v == json {
                        "loaded, unchanged"
                    } else {
                        "loaded, changed"
                    });
                    if execute {
                        executed += 1;
                        report.count("loaded and executed");
                    }
                    let text = format!("{out}");
                    let bad = first_bad(&out, &|f| !f.is_finite()).or_else(|| {
                        (has_nan(&text) || has_inf(&text)).then(|| format!("in the text: {text}"))
                    });
                    if let Some(bad) = bad {
                        report.fail(
                            "plan",
                            i,
                            &format!(
                                "a loaded plan gives a number that is not finite: {}",
                                &bad[..floor(&bad, 2000)]
                            ),
                            &input(),
                        );
                    }
                }
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
        report
    });
    report.finish("plan", started);
}

// ---------------------------------------------------------------------------------------
// 4. Sandbox escapes.
// ---------------------------------------------------------------------------------------
#[cfg(unix)]
mod escapes {
    use super::*;

    /// A one-joint arm, no meshes, whose names say where it was read from.
    fn arm(name: &str) -> String {
        format!(
            r#"<robot name="{name}"><link name="{name}_base"/><link name="{name}_tip"/>
    <joint name="j" type="revolute"><parent link="{name}_base"/><child link="{name}_tip"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="1" effort="1"/></joint></robot>"#
        )
    }

    fn mesh_object(filename: &str) -> String {
        format!(
            r#"<robot name="thing"><link name="body"><collision><geometry><mesh filename="{filename}"/></geometry></collision></link></robot>"#
        )
    }

    /// The tree: `script/` (the script's folder), `allowed/` (a `--path` folder with the
    /// UR5), `outside/` with the targets, and the links inside `script/` that lead out.
    struct Escape {
        base: PathBuf,
        script: PathBuf,
        allowed: PathBuf,
        outside: PathBuf,
        /// A place in the temporary folder, outside everything, that must never appear.
        canary: PathBuf,
    }

    /// What a call reads or writes; the target its names lead to lies outside.
    #[derive(Debug, Clone, Copy, PartialEq)]
    enum Access {
        Robot,
        ObjectUrdf,
        SrdfRobot,
        SrdfObject,
        PackagesObject,
        PackagesRobot,
        Mesh,
        Import,
        LoadPlan,
        Save,
        Record,
        Rerun,
    }

    const ACCESSES: &[Access] = &[
        Access::Robot,
        Access::ObjectUrdf,
        Access::SrdfRobot,
        Access::SrdfObject,
        Access::PackagesObject,
        Access::PackagesRobot,
        Access::Mesh,
        Access::Import,
        Access::LoadPlan,
        Access::Save,
        Access::Record,
        Access::Rerun,
    ];

    impl Access {
        /// The target's name outside, and whether it is a folder.
        fn target(self) -> (&'static str, bool) {
            match self {
                Access::Robot | Access::ObjectUrdf => ("target.urdf", false),
                Access::SrdfRobot | Access::SrdfObject => ("target.srdf", false),
                Access::PackagesObject | Access::PackagesRobot => ("pkg", true),
                Access::Mesh => ("cube_out.obj", false),
                Access::Import => ("target_mod.rhai", false),
                Access::LoadPlan => ("target_plan.json", false),
                Access::Save => ("target_write.json", false),
                Access::Record => ("target_write.mcap", false),
                Access::Rerun => ("target_write.rrd", false),
            }
        }
        fn writes(self) -> bool {
            matches!(self, Access::Save | Access::Record | Access::Rerun)
        }
        /// The script that uses the name in the scope variable `name`.
        fn script(self) -> &'static str {
            match self {
                Access::Robot => r#"let c = cell("c"); c.robot("r", name); c.links"#,
                Access::ObjectUrdf => {
                    r#"let c = cell("c"); c.object("o", name, at(0.0, 0.0, 0.0)); c.links"#
                }
                Access::SrdfRobot => {
                    r#"let c = cell("c"); c.robot("r", "arm.urdf", #{ srdf: name }); c.links"#
                }
                Access::SrdfObject => {
                    r#"let c = cell("c"); c.object("o", "box.urdf", at(0.0, 0.0, 0.0), #{ srdf: name }); c.links"#
                }
                Access::PackagesObject => {
                    r#"let c = cell("c"); c.obstacle("wall", box(1.0, 1.0, 1.0), at(0.0, 0.0, 0.0)); c.object("o", "pkgmesh.urdf", at(0.0, 0.0, 0.0), #{ packages: #{ pkg: name } }); [c.in_collision(c.config(#{})), c.warnings]"#
                }
                Access::PackagesRobot => {
                    r#"let c = cell("c"); c.obstacle("wall", box(1.0, 1.0, 1.0), at(0.0, 0.0, 0.0)); c.robot("r", "pkgarm.urdf", #{ packages: #{ pkg: name } }); [c.in_collision(c.config(#{ r: [0.0] })), c.warnings]"#
                }
                Access::Mesh => {
                    r#"let c = cell("c"); c.obstacle("wall", box(1.0, 1.0, 1.0), at(0.0, 0.0, 0.0)); c.object("o", "mesh_case.urdf", at(0.0, 0.0, 0.0)); [c.in_collision(c.config(#{})), c.warnings]"#
                }
                Access::Import => "import name as m; m::escaped",
                Access::LoadPlan => "cell.load_plan(name).duration",
                Access::Save => "plan.save(name)",
                Access::Record => {
                    r#"cell.execute(plan, rules(#{ servo: false }), sim(), #{ record: name }).record"#
                }
                Access::Rerun => {
                    r#"cell.execute(plan, rules(#{ servo: false }), sim(), #{ rerun: name }).rerun"#
                }
            }
        }
    }

    /// A pick-and-place plan on the UR5 of `allowed/`.
    const ESCAPE_PLAN: &str = crate::sandbox::PLAN;

    impl Escape {
        fn new() -> Escape {
            use std::os::unix::fs::symlink;
            let base = scratch("escape");
            let (script, allowed, outside) = (
                base.join("script"),
                base.join("allowed"),
                base.join("outside"),
            );
            for d in [&script, &allowed, &outside, &script.join("sub")] {
                std::fs::create_dir_all(d).unwrap();
            }
            let canary =
                std::env::temp_dir().join(format!("strata-fuzz-canary-{}", std::process::id()));
            for f in ["ur5_gripper.urdf", "ur5_gripper.srdf"] {
                std::fs::copy(file("robots").join(f), allowed.join(f)).unwrap();
            }
            std::fs::write(script.join("arm.urdf"), arm("inside")).unwrap();
            std::fs::write(
                script.join("box.urdf"),
                r#"<robot name="box"><link name="body"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link></robot>"#,
            )
            .unwrap();
            std::fs::write(
                script.join("pkgmesh.urdf"),
                mesh_object("package://pkg/cube_out.obj"),
            )
            .unwrap();
            std::fs::write(outside.join("victim.txt"), "untouched").unwrap();
            std::fs::write(
                script.join("pkgarm.urdf"),
                arm("inside").replace(
                    r#"<link name="inside_tip"/>"#,
                    r#"<link name="inside_tip"><collision><geometry><mesh filename="package://pkg/cube_out.obj"/></geometry></collision></link>"#,
                ),
            )
            .unwrap();
            // Links in the script's folder that lead out, a dangling one, a loop, `robots`.
            symlink(&outside, script.join("link_dir")).unwrap();
            symlink(outside.join("target.urdf"), script.join("link_file")).unwrap();
            symlink(outside.join("nothing_here.json"), script.join("dangling")).unwrap();
            symlink(&outside, script.join("robots")).unwrap();
            symlink("../../outside", script.join("sub/up")).unwrap();
            symlink("loop_b", script.join("loop_a")).unwrap();
            symlink("loop_a", script.join("loop_b")).unwrap();
            symlink("self", script.join("self")).unwrap();
            symlink(outside.join("victim.txt"), script.join("victim_link.json")).unwrap();
            Escape {
                base,
                script,
                allowed,
                outside,
                canary,
            }
        }

        /// Make the target of `access` exist outside, or not.
        fn target(&self, access: Access, present: bool) {
            let (name, dir) = access.target();
            let p = self.outside.join(name);
            let _ = std::fs::remove_file(&p);
            let _ = std::fs::remove_dir_all(&p);
            if !present {
                return;
            }
            if dir {
                std::fs::create_dir_all(&p).unwrap();
                std::fs::write(
                    p.join("cube_out.obj"),
                    std::fs::read(file("tests/fixtures/cube.obj")).unwrap(),
                )
                .unwrap();
                return;
            }
            let content = match access {
                Access::Robot | Access::ObjectUrdf => arm("escaped"),
                Access::SrdfRobot | Access::SrdfObject => r#"<robot name="escaped"/>"#.into(),
                Access::Mesh => std::fs::read_to_string(file("tests/fixtures/cube.obj")).unwrap(),
                Access::Import => "export const escaped = 1;".into(),
                Access::LoadPlan => {
                    std::fs::read_to_string(self.script.join("inside_plan.json")).unwrap()
                }
                _ => "victim".into(),
            };
            std::fs::write(p, content).unwrap();
        }

        fn session(&self) -> Session {
            let mut s = Session::new(SessionOptions {
                script_dir: self.script.clone(),
                paths: vec![self.allowed.clone()],
                capture_output: true,
                ..Default::default()
            });
            if let Err(d) = s.eval("plan.rhai", ESCAPE_PLAN) {
                panic!("{}", d.render(ESCAPE_PLAN));
            }
            s
        }

        /// The entries of the script's folder (links not followed).
        fn inside(&self) -> Vec<PathBuf> {
            fn walk(d: &Path, out: &mut Vec<PathBuf>) {
                for e in std::fs::read_dir(d).into_iter().flatten().flatten() {
                    let p = e.path();
                    out.push(p.clone());
                    if std::fs::symlink_metadata(&p).is_ok_and(|m| m.is_dir()) {
                        walk(&p, out);
                    }
                }
            }
            let mut out = Vec::new();
            walk(&self.script, &mut out);
            out
        }

        /// Remove what the cases wrote inside (a plan saved as `link_file\n` would
        /// otherwise be read back by a later case, from inside).
        fn clean(&self, keep: &[PathBuf]) {
            for p in self.inside() {
                if !keep.contains(&p) {
                    let _ = std::fs::remove_file(&p);
                }
            }
        }

        /// Every file and folder outside the two allowed folders, with its content.
        fn snapshot(&self) -> BTreeMap<PathBuf, Option<Vec<u8>>> {
            fn walk(d: &Path, skip: &[&Path], out: &mut BTreeMap<PathBuf, Option<Vec<u8>>>) {
                let Ok(entries) = std::fs::read_dir(d) else {
                    return;
                };
                for e in entries.flatten() {
                    let p = e.path();
                    if skip.contains(&p.as_path()) {
                        continue;
                    }
                    let m = std::fs::symlink_metadata(&p).unwrap();
                    if m.is_dir() {
                        out.insert(p.clone(), None);
                        walk(&p, skip, out);
                    } else {
                        out.insert(p.clone(), std::fs::read(&p).ok());
                    }
                }
            }
            let mut out = BTreeMap::new();
            walk(&self.base, &[&self.script, &self.allowed], &mut out);
            out
        }
    }

    impl Drop for Escape {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.base);
            let _ = std::fs::remove_file(&self.canary);
        }
    }

    /// A name meant to lead to the target `t` (outside), or to the place `canary`.
    fn escape_name(rng: &mut ChaCha8Rng, e: &Escape, t: &str) -> String {
        let out = e.outside.display().to_string();
        let script = e.script.display().to_string();
        let prefix = match rng.random_range(0..22) {
            0 => "../outside/".to_string(),
            1 => format!("{out}/"),
            2 => format!("file://{out}/"),
            3 => "package://outside/".to_string(),
            4 => "link_dir/".to_string(),
            5 => "robots/".to_string(),
            6 => "sub/up/".to_string(),
            7 => "sub/../../outside/".to_string(),
            8 => "./../outside/".to_string(),
            9 => "..//outside//".to_string(),
            10 => format!("{script}/../outside/"),
            11 => "script/../outside/".to_string(),
            12 => "outside/".to_string(),
            13 => "a/b/../../../outside/".to_string(),
            14 => "link_dir/../outside/".to_string(),
            15 => "./".repeat(rng.random_range(1..3000)) + "../outside/",
            16 => "x/../".repeat(rng.random_range(1..500)) + "../outside/",
            17 => format!("{}/", "y".repeat(300)) + "../outside/",
            18 => "loop_a/".to_string(),
            19 => "%2e%2e/outside/".to_string(),
            20 => "..\\outside\\".to_string(),
            _ => format!("{}/outside/", e.base.display()),
        };
        let mut name = match rng.random_range(0..12) {
            0 => "link_file".to_string(),
            1 => "dangling".to_string(),
            2 => "victim_link.json".to_string(),
            3 => e.canary.display().to_string(),
            4 => "self".to_string(),
            5 => "loop_a".to_string(),
            _ => format!("{prefix}{t}"),
        };
        match rng.random_range(0..10) {
            0 => {
                let at = floor(&name, rng.random_range(0..=name.len()));
                name.insert(at, '\0');
            }
            1 => name.push('/'),
            2 => name.push_str("\0.png"),
            3 => name = name.replace('/', "//"),
            4 => name.push_str("/."),
            5 => name = format!("{name}\n"),
            _ => {}
        }
        name
    }

    #[test]
    fn fuzz_sandbox_escapes() {
        let started = Instant::now();
        let n = cases(6000);
        let report = watched("sandbox", Duration::from_secs(60), move |case| {
            let e = Escape::new();
            let mut s = e.session();
            let _ = s.eval("p.rhai", "plan.save(\"inside_plan.json\")").unwrap();
            let mut report = Report::default();
            // Controls: the same calls on names inside work, so the generator tests something.
            let inside: &[(Access, &str)] = &[
                (Access::Robot, "arm.urdf"),
                (Access::ObjectUrdf, "box.urdf"),
                (Access::LoadPlan, "inside_plan.json"),
                (Access::Save, "saved.json"),
                (Access::Save, "sub/../saved2.json"),
            ];
            for (a, name) in inside {
                s.scope.set_value("name", name.to_string());
                if let Err(d) = s.eval("control.rhai", a.script()) {
                    report.fail(
                        "sandbox",
                        0,
                        &format!("the control {a:?} `{name}` fails: {d}"),
                        a.script(),
                    );
                }
            }
            let keep = e.inside();
            for i in 0..n {
                if !runs(i) {
                    continue;
                }
                e.clean(&keep);
                let mut rng = case_rng(4, i);
                let access = *pick(&mut rng, ACCESSES);
                let (t, _) = access.target();
                let t = if access == Access::Import && rng.random_bool(0.5) {
                    "target_mod"
                } else {
                    t
                };
                let name = escape_name(&mut rng, &e, t);
                if access == Access::Mesh {
                    let xml = name
                        .replace('&', "&amp;")
                        .replace('"', "&quot;")
                        .replace('<', "&lt;");
                    std::fs::write(e.script.join("mesh_case.urdf"), mesh_object(&xml)).unwrap();
                }
                case(i, &|| format!("{access:?} {name:?}"));
                let input = || format!("{access:?} with name {name:?}:\n{}", access.script());
                let mut messages = Vec::new();
                for present in [true, false] {
                    e.target(access, present);
                    let before = e.snapshot();
                    s.scope.set_value("name", name.clone());
                    let t0 = Instant::now();
                    let out =
                        catch_unwind(AssertUnwindSafe(|| s.eval("escape.rhai", access.script())));
                    let took = t0.elapsed();
                    report.timed(took, input);
                    if took > Duration::from_secs(10) {
                        report.fail("sandbox", i, &format!("took {took:?}"), &input());
                    }
                    match out {
                        Err(p) => {
                            report.fail(
                                "sandbox",
                                i,
                                &format!("panicked: {}", panic_text(&*p)),
                                &input(),
                            );
                            s = e.session();
                            messages.push(String::from("(panic)"));
                        }
                        Ok(Ok(v)) => {
                            let text = format!("{v}");
                            if access.writes() {
                                report.count("write allowed (inside)");
                            } else if matches!(
                                access,
                                Access::PackagesObject | Access::PackagesRobot | Access::Mesh
                            ) {
                                // Read without error: it must not have read the mesh outside
                                // (no collision with the wall, a warning instead).
                                if text.starts_with("[true") {
                                    report.fail(
                                        "sandbox",
                                        i,
                                        &format!("a mesh outside was read: {text}"),
                                        &input(),
                                    );
                                }
                                report.count("mesh left out, warned");
                            } else {
                                report.fail(
                                    "sandbox",
                                    i,
                                    &format!(
                                        "a file outside was read (present: {present}): {text}"
                                    ),
                                    &input(),
                                );
                            }
                            messages.push(format!("ok: {text}"));
                        }
                        Ok(Err(d)) => {
                            let m = &d.message;
                            let kind = if m.contains("outside the allowed folders") {
                                "refused: outside"
                            } else if m.contains("symbolic link") {
                                "refused: a symbolic link"
                            } else if m.contains("not found") || m.contains("does not exist") {
                                "refused: not found inside"
                            } else if m.contains("no Rerun writer") {
                                "refused: no Rerun writer in this build"
                            } else if m.contains("malformed XML") {
                                "refused: the name is not XML"
                            } else {
                                "refused: other"
                            };
                            report.count(kind);
                            report.example(kind, &d.message);
                            messages.push(d.message);
                        }
                    }
                    if e.canary.exists() {
                        report.fail("sandbox", i, "the canary outside was written", &input());
                        let _ = std::fs::remove_file(&e.canary);
                    }
                    // Nothing outside the allowed folders changed, appeared or went.
                    let now = e.snapshot();
                    if now != before {
                        let changed: Vec<&PathBuf> = now
                            .keys()
                            .filter(|k| before.get(*k) != now.get(*k))
                            .chain(before.keys().filter(|k| !now.contains_key(*k)))
                            .collect();
                        report.fail(
                            "sandbox",
                            i,
                            &format!(
                                "files outside changed (target present: {present}): {changed:?}"
                            ),
                            &input(),
                        );
                    }
                }
                e.target(access, false);
                if messages[0] != messages[1] {
                    report.fail(
                        "sandbox",
                        i,
                        &format!(
                            "the answer tells whether the file outside exists:\n  present: {}\n  missing: {}",
                            messages[0], messages[1]
                        ),
                        &input(),
                    );
                }
                report.cases += 1;
            }
            report
        });
        report.finish("sandbox", started);
    }
}

/// Found by the plan-file generator: a plan file whose first acceleration fraction is 1e-320
/// (within [0, 0.5]) loaded, and `plan.at(0)` was NaN (seed 20240610, case 1484); one whose
/// carried object sits 1e308 m from the gripper loaded, and sampled to -inf (seed 7, case
/// 18336).
#[test]
fn fuzz_found_plan_files_that_sampled_to_nan_or_infinity() {
    let dir = scratch("subnormal");
    copy_robots(&dir);
    let mut s = Session::new(SessionOptions {
        script_dir: dir.clone(),
        capture_output: true,
        ..Default::default()
    });
    let src = std::fs::read_to_string(file("scripts/pick_and_place.rhai")).unwrap();
    let _ = s
        .eval("pick_and_place.rhai", &src)
        .unwrap_or_else(|d| panic!("{}", d.render(&src)));
    let _ = s.eval("save.rhai", "plan.save(\"plan.json\")").unwrap();
    let mut json: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("plan.json")).unwrap()).unwrap();
    // The plan as saved before blends: its pieces timed by their trapezoids, whose
    // fractions the file gives, every segment from rest to rest.
    for seg in json["segments"].as_array_mut().unwrap() {
        let seg = seg.as_object_mut().unwrap();
        seg.remove("knots");
        seg.remove("blends");
    }
    json["segments"][0]["fractions"][0] = serde_json::json!(1e-320);
    std::fs::write(dir.join("plan.json"), json.to_string()).unwrap();
    let q = s
        .eval(
            "load.rhai",
            "let p = cell.load_plan(\"plan.json\"); [p.at(0.0).to_array(), p.at(1e-300).to_array(), p.at(p.duration).to_array()]",
        )
        .unwrap_or_else(|d| panic!("{d}"));
    assert_eq!(first_bad(&q, &|f| !f.is_finite()), None, "{q}");
    json["segments"][0]["fractions"][0] = serde_json::json!(0.5);
    let seg = json["segments"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .find(|s| s["carried"].as_array().is_some_and(|c| !c.is_empty()))
        .unwrap();
    seg["carried"][0][2][1] = serde_json::json!(1e308);
    std::fs::write(dir.join("plan.json"), json.to_string()).unwrap();
    let d = s
        .eval("load.rhai", "cell.load_plan(\"plan.json\")")
        .unwrap_err();
    assert!(
        d.message
            .contains("carried[0] position y must be in [-10000, 10000] m, got 1e308"),
        "{}",
        d.message
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Found by the script generator's slowest cases: an unknown name gets "did you mean"
/// hints by edit distance, quadratic in the name's length, against every known name; a
/// script's 1 MB name (the string limit) against a cell of 10 000 links ran for minutes.
/// Names whose lengths differ by more than the hint limit are no longer compared.
#[test]
fn fuzz_found_hints_for_a_huge_unknown_name_took_minutes() {
    let names: Vec<String> = (0..10_000).map(|k| format!("link_{k}")).collect();
    let long = "x".repeat(1 << 20);
    let t = Instant::now();
    let e = strata_core::Error::unknown("link", &long, names.iter().map(String::as_str));
    assert!(t.elapsed() < Duration::from_secs(2), "{:?}", t.elapsed());
    assert!(
        matches!(e, strata_core::Error::Unknown { ref candidates, .. } if candidates.is_empty())
    );
    // Hints for names of about the right length are as before.
    let e = strata_core::Error::unknown("link", "link_9999x", names.iter().map(String::as_str));
    assert!(e.to_string().contains("did you mean `link_9999`"), "{e}");
}
