//! Every ```rhai block of the book runs. A block whose info string is
//! `rhai,fails=TEXT` must fail with TEXT in its message; `rhai,no_run` blocks are only
//! checked statically; a `rhai,check` block is a script with mistakes, and the ```text
//! block after it must be exactly what `strata check` prints for it; a `rhai,output`
//! block must print exactly the ```text block that follows it.

use crate::root;
use strata_dsl::{check, Session, SessionOptions};

fn blocks(md: &str) -> Vec<(usize, String, String)> {
    let mut out = Vec::new();
    let mut cur: Option<(usize, String, String)> = None;
    for (n, line) in md.lines().enumerate() {
        match &mut cur {
            None => {
                if let Some(info) = line.trim_start().strip_prefix("```rhai") {
                    cur = Some((
                        n + 1,
                        info.trim_start_matches(',').to_string(),
                        String::new(),
                    ));
                }
            }
            Some((_, _, body)) => {
                if line.trim_start().starts_with("```") {
                    out.push(cur.take().unwrap());
                } else {
                    body.push_str(line);
                    body.push('\n');
                }
            }
        }
    }
    out
}

/// The body of the first ```text block after line `line` (1-based) of `md`.
fn text_after(md: &str, line: usize) -> Option<String> {
    let mut lines = md.lines().skip(line);
    // The end of the block that starts at `line`, then the next ```text.
    lines.by_ref().find(|l| l.trim_start().starts_with("```"))?;
    lines.by_ref().find(|l| l.trim() == "```text")?;
    let body: Vec<&str> = lines
        .take_while(|l| !l.trim_start().starts_with("```"))
        .collect();
    Some(body.join("\n"))
}

/// `md` with the body of the first ```text block after line `line` replaced by `body`.
fn with_text_after(md: &str, line: usize, body: &str) -> String {
    let lines: Vec<&str> = md.lines().collect();
    let mut i = line;
    while i < lines.len() && !lines[i].trim_start().starts_with("```") {
        i += 1;
    }
    i += 1;
    while i < lines.len() && lines[i].trim() != "```text" {
        i += 1;
    }
    let start = i + 1;
    let mut end = start;
    while end < lines.len() && !lines[end].trim_start().starts_with("```") {
        end += 1;
    }
    let mut out: Vec<&str> = lines[..start.min(lines.len())].to_vec();
    out.extend(body.lines());
    out.extend_from_slice(&lines[end.min(lines.len())..]);
    out.join("\n") + "\n"
}

/// Every page of the book: its path and its text.
fn pages() -> Vec<(std::path::PathBuf, String)> {
    let mut out: Vec<_> = std::fs::read_dir(root().join("book/src"))
        .unwrap()
        .map(|entry| entry.unwrap().path())
        .filter(|path| path.extension().is_some_and(|e| e == "md"))
        .map(|path| {
            let md = std::fs::read_to_string(&path).unwrap();
            (path, md)
        })
        .collect();
    out.sort();
    out
}

#[test]
fn every_rhai_block_in_the_book_runs() {
    let mut count = 0;
    // With STRATA_BLESS_BOOK set, a `rhai,output` block whose output changed has its
    // ```text block rewritten instead of failing (for a developer who changed the plans on
    // purpose: the diff then shows every output that moved).
    let bless = std::env::var_os("STRATA_BLESS_BOOK").is_some();
    for (path, md) in pages() {
        let mut blessed = md.clone();
        for (line, info, body) in blocks(&md) {
            count += 1;
            let name = format!("{}:{line}", path.display());
            // Scripts in the book run from the repository root, like the README's commands.
            let mut s = Session::new(SessionOptions {
                script_dir: root(),
                capture_output: true,
                ..Default::default()
            });
            if info == "check" {
                // The ```text block after it is what `strata check script.rhai` prints.
                let found = check::check(&s, "script.rhai", &body);
                let shown = text_after(&md, line).unwrap_or_default();
                assert_eq!(
                    check::render_all(&found, &body).trim_end(),
                    shown.trim_end(),
                    "{name}: the output shown is not what `strata check` prints"
                );
                assert!(!found.is_empty(), "{name}: a check example finds nothing");
                continue;
            }
            if info == "no_run" {
                let found = check::check(&s, &name, &body);
                assert!(found.is_empty(), "{name}: {found:?}");
                continue;
            }
            let result = s.eval(&name, &body);
            match info.strip_prefix("fails=") {
                Some(expect) => {
                    let d = result.expect_err(&format!("{name} should fail with `{expect}`"));
                    assert!(
                        d.message.contains(expect),
                        "{name}: expected `{expect}`, got `{}`",
                        d.message
                    );
                }
                None => {
                    if let Err(d) = result {
                        panic!("{name}: {}", d.render(&body));
                    }
                    if info == "output" {
                        let shown = text_after(&md, line)
                            .unwrap_or_else(|| panic!("{name}: no ```text block after it"));
                        let printed = s.take_output().join("\n");
                        if bless && printed != shown.trim_end() {
                            blessed = with_text_after(&blessed, line, &printed);
                        } else {
                            assert_eq!(
                                printed,
                                shown.trim_end(),
                                "{name}: the book shows another output"
                            );
                        }
                    }
                    // A block that runs has nothing for `check` to find: no false alarms.
                    let s = Session::new(SessionOptions {
                        script_dir: root(),
                        ..Default::default()
                    });
                    let found = check::check(&s, &name, &body);
                    assert!(found.is_empty(), "{name}: check finds {found:?}");
                }
            }
        }
        if blessed != md {
            std::fs::write(&path, blessed).unwrap();
        }
    }
    assert!(count >= 5, "the book has only {count} rhai blocks");
}

/// The book's Rust listings are files of the repository (`tests/e2e/examples.rs` runs
/// them): every ```rust block is one `{{#include FILE}}` of a file that exists.
#[test]
fn every_rust_listing_in_the_book_is_an_included_file() {
    let mut count = 0;
    for (path, md) in pages() {
        let mut lines = md.lines().enumerate();
        while let Some((n, line)) = lines.next() {
            if !line.trim_start().starts_with("```rust") {
                continue;
            }
            let name = format!("{}:{}", path.display(), n + 1);
            let body: Vec<&str> = lines
                .by_ref()
                .map(|(_, l)| l)
                .take_while(|l| !l.trim_start().starts_with("```"))
                .collect();
            let [include] = body[..] else {
                panic!("{name}: a Rust listing is one {{{{#include FILE}}}} line, got {body:?}");
            };
            let file = include
                .trim()
                .strip_prefix("{{#include ")
                .and_then(|r| r.strip_suffix("}}"))
                .unwrap_or_else(|| panic!("{name}: `{include}` is not an include"));
            let file = file.split(':').next().unwrap_or(file);
            assert!(
                root().join("book/src").join(file).is_file(),
                "{name}: no file {file}"
            );
            count += 1;
        }
    }
    assert!(count >= 5, "the book has only {count} Rust listings");
}

/// The figure of the pick-and-place graph (`book/src/pick_and_place_graph.svg`) is the
/// current graph: its state and edge names are those of `graph.dot()` for
/// `scripts/pick_and_place.rhai`, and the file is exactly what the renderer draws from it
/// (`cargo run --release -p strata-tests --example graph_figure` writes it again).
#[test]
fn the_graph_figure_is_the_current_graph() {
    use strata_tests::figure;
    let dot = figure::pick_and_place_dot(&root()).unwrap_or_else(|e| panic!("{e}"));
    let (nodes, edges) = figure::parse_dot(&dot).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((nodes.len(), edges.len()), (5, 10), "{dot}");
    let svg = std::fs::read_to_string(root().join(figure::FIGURE)).unwrap();
    let (states, edge_names) = figure::svg_names(&svg);
    let sorted = |mut v: Vec<String>| {
        v.sort();
        v
    };
    assert_eq!(
        sorted(states),
        sorted(nodes.iter().map(|n| n.label.clone()).collect()),
        "the figure's states are not the graph's: regenerate it"
    );
    assert_eq!(
        sorted(edge_names),
        sorted(edges.iter().map(|e| e.label.clone()).collect()),
        "the figure's edges are not the graph's: regenerate it"
    );
    assert!(
        svg == figure::render_svg(&nodes, &edges),
        "{} is not what the renderer draws from the current graph: run \
         `cargo run --release -p strata-tests --example graph_figure`",
        figure::FIGURE
    );
    // The pages that show it embed this file.
    for page in ["manipulation.md", "glossary.md"] {
        let md = std::fs::read_to_string(root().join("book/src").join(page)).unwrap();
        assert!(
            md.contains("(pick_and_place_graph.svg)"),
            "{page} lacks the figure"
        );
    }
}

/// The book and the README cite the papers by title and the book's own sections, never
/// documents that are not in the repository.
#[test]
fn the_book_cites_nothing_outside_the_repository() {
    let mut texts = pages();
    let readme = root().join("README.md");
    texts.push((readme.clone(), std::fs::read_to_string(&readme).unwrap()));
    for dir in ["scripts"] {
        for entry in std::fs::read_dir(root().join(dir)).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "rhai") {
                let text = std::fs::read_to_string(&path).unwrap();
                texts.push((path, text));
            }
        }
    }
    let mut cited = Vec::new();
    for (path, text) in &texts {
        for (n, line) in text.lines().enumerate() {
            let lower = line.to_lowercase();
            // The marks are put together here, not written out, so that this file does not
            // itself read as citing what it looks for.
            let marks = [
                ["seed", " 00"].concat(),
                ["algorithms", ".md"].concat(),
                ["algorithms", " reference"].concat(),
                ["shared", "/"].concat(),
            ];
            let mut found: Vec<String> = marks
                .into_iter()
                .filter(|w| lower.contains(w.as_str()))
                .collect();
            found.extend(
                (1..=9)
                    .map(|k| format!("[P{k}]"))
                    .filter(|w| line.contains(w.as_str())),
            );
            // Test numbers of that reference: `T7.1`, `T1.3`.
            let bytes = line.as_bytes();
            for i in 0..bytes.len().saturating_sub(3) {
                let before = i == 0 || !bytes[i - 1].is_ascii_alphanumeric();
                if before
                    && bytes[i] == b'T'
                    && bytes[i + 1].is_ascii_digit()
                    && bytes[i + 2] == b'.'
                    && bytes[i + 3].is_ascii_digit()
                {
                    found.push(line[i..i + 4].to_string());
                }
            }
            for f in found {
                cited.push(format!(
                    "{}:{}: `{f}` in `{}`",
                    path.display(),
                    n + 1,
                    line.trim()
                ));
            }
        }
    }
    assert!(
        cited.is_empty(),
        "references to documents outside the repository:\n{}",
        cited.join("\n")
    );
}

/// The first column of the Markdown table under `heading` in `md`: the first `code` span
/// of each row.
fn table_keys(md: &str, heading: &str) -> Vec<String> {
    let start = md.find(heading).unwrap_or_else(|| panic!("no `{heading}`"));
    md[start..]
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .skip(2)
        .filter_map(|row| {
            let cell = row.split('|').nth(1)?;
            let code = cell.split('`').nth(1)?;
            Some(code.split([':', ' ']).next().unwrap_or(code).to_string())
        })
        .collect()
}

/// The simulator's table of faults lists every option `sim()`
/// accepts, no more: the list comes from `sim`'s own error for an unknown option.
#[test]
fn the_simulator_page_lists_every_fault() {
    let md = std::fs::read_to_string(root().join("book/src/execution.md")).unwrap();
    let mut listed = table_keys(&md, "## The simulator and its faults");
    let mut s = Session::new(SessionOptions {
        capture_output: true,
        ..Default::default()
    });
    let d = s.eval("t.rhai", "sim(#{ nope: 1 })").unwrap_err();
    let (_, known) = d
        .message
        .split_once("use ")
        .unwrap_or_else(|| panic!("{}", d.message));
    let mut known: Vec<String> = known.split(", ").map(|k| k.trim().to_string()).collect();
    listed.sort();
    known.sort();
    assert_eq!(listed, known);
    // And it says what kind of simulator it is.
    for claim in [
        "kinematic",
        "no physics",
        "stays exactly where it was let go",
    ] {
        assert!(md.contains(claim), "execution.md lacks `{claim}`");
    }
}

/// The DOT listing of the manipulation chapter is `graph.dot()` of the pick and place,
/// line for line (its `//` comments aside).
#[test]
fn the_books_dot_listing_is_what_graph_dot_prints() {
    let dot = strata_tests::figure::pick_and_place_dot(&root()).unwrap_or_else(|e| panic!("{e}"));
    let md = std::fs::read_to_string(root().join("book/src/manipulation.md")).unwrap();
    let start = md.find("```text\ndigraph").expect("the DOT listing") + 8;
    let end = start + md[start..].find("```").unwrap();
    let listing: Vec<&str> = md[start..end]
        .lines()
        .map(|l| l.split("  //").next().unwrap_or(l).trim_end())
        .collect();
    let printed: Vec<&str> = dot.lines().collect();
    assert_eq!(listing, printed);
}

/// The install step: the book and the README say how to install the
/// `strata` tool and which Rust it needs, as Cargo.toml declares them.
#[test]
fn the_install_step_matches_the_manifests() {
    let manifest = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    let version = manifest
        .lines()
        .find_map(|l| l.strip_prefix("rust-version = "))
        .map(|v| v.trim_matches('"'))
        .expect("the workspace declares rust-version");
    let dsl = std::fs::read_to_string(root().join("dsl/Cargo.toml")).unwrap();
    assert!(
        dsl.contains("[[bin]]\nname = \"strata\""),
        "the tool is `strata`"
    );
    for page in ["book/src/getting-started.md", "README.md"] {
        let text = std::fs::read_to_string(root().join(page)).unwrap();
        for want in [
            "cargo install --path dsl".to_string(),
            format!("Rust {version} or newer"),
            "--path".to_string(),
        ] {
            assert!(text.contains(&want), "{page} lacks `{want}`");
        }
    }
}

/// mdBook's id of a heading: alphanumerics, `_` and `-` kept (lower case), white space
/// made `-`, the rest dropped.
fn heading_id(heading: &str) -> String {
    heading
        .chars()
        .filter_map(|c| {
            if c.is_alphanumeric() || c == '_' || c == '-' {
                Some(c.to_ascii_lowercase())
            } else if c.is_whitespace() {
                Some('-')
            } else {
                None
            }
        })
        .collect()
}

/// Every link between the book's pages (`page.md`, `page.md#id`, `#id`) leads to a page
/// that exists and a heading it has: the glossary's terms are linked from the pages that
/// use them, and a renamed heading must not leave a dead link.
#[test]
fn every_link_in_the_book_leads_somewhere() {
    let pages = pages();
    let ids = |md: &str| -> Vec<String> {
        let mut fenced = false;
        md.lines()
            .filter(|l| {
                if l.trim_start().starts_with("```") {
                    fenced = !fenced;
                }
                !fenced && l.starts_with('#')
            })
            .map(|l| heading_id(l.trim_start_matches('#').trim()))
            .collect()
    };
    let mut count = 0;
    for (path, md) in &pages {
        for piece in md.split("](").skip(1) {
            let Some(target) = piece.split(')').next() else {
                continue;
            };
            if target.contains("://") || target.ends_with(".svg") || target.contains(' ') {
                continue;
            }
            let (file, id) = target.split_once('#').unwrap_or((target, ""));
            let page = if file.is_empty() {
                path.clone()
            } else {
                path.with_file_name(file)
            };
            let Some((_, text)) = pages.iter().find(|(p, _)| *p == page) else {
                panic!("{}: link to `{target}`: no page {file}", path.display());
            };
            if !id.is_empty() {
                assert!(
                    ids(text).iter().any(|h| h == id),
                    "{}: link to `{target}`: {file} has no heading with id `{id}`",
                    path.display()
                );
            }
            count += 1;
        }
    }
    assert!(count >= 20, "only {count} links between pages");
}

/// The performance page is one table per benchmark, each with the
/// command that measures it again, and every command names a real bench target or script.
#[test]
fn every_benchmark_on_the_performance_page_can_be_rerun() {
    let md = std::fs::read_to_string(root().join("book/src/performance.md")).unwrap();
    let sections: Vec<&str> = md.split("\n## ").skip(1).collect();
    assert!(sections.len() >= 8, "{} sections", sections.len());
    for sec in &sections {
        let title = sec.lines().next().unwrap_or_default();
        assert!(
            sec.contains("| what it measures | Strata |"),
            "`{title}`: no table of what it measures, the figure and what it compares to"
        );
        assert!(
            sec.contains("`cargo bench -p ")
                || sec.contains("`strata bench ")
                || sec.contains("`strata run ")
                || sec.contains("`strata sweep "),
            "`{title}`: no command to measure it again"
        );
    }
    let words: Vec<&str> = md.split(|c: char| c.is_whitespace() || c == '`').collect();
    for w in words.windows(4) {
        if let ["-p", package, "--bench", name] = w {
            let dir = package.strip_prefix("strata-").unwrap_or(package);
            let manifest = std::fs::read_to_string(root().join(dir).join("Cargo.toml")).unwrap();
            assert!(
                manifest.contains(&format!("[[bench]]\nname = \"{name}\"")),
                "no bench `{name}` in {package}"
            );
        }
    }
    for w in &words {
        if let Some(script) = w.strip_prefix("scripts/") {
            let script = script.trim_end_matches(|c: char| !c.is_alphanumeric());
            let path = root()
                .join("scripts")
                .join(format!("{}.rhai", script.trim_end_matches(".rhai")));
            assert!(path.is_file(), "no {}", path.display());
        }
    }
    assert!(
        root().join("CHANGELOG.md").is_file(),
        "the history lives in CHANGELOG.md"
    );
}
