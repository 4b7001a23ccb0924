//! The docs stay true to the repository: every file they cite as the
//! source of a figure, a test or a command exists, and the command line's
//! reference lists every flag the program has.

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize().unwrap()
}

/// The project's own docs: the README, ARCHITECTURE.md, CHANGELOG.md and
/// every Markdown file under docs/.
fn doc_files() -> Vec<PathBuf> {
    let root = repo();
    let mut v: Vec<PathBuf> = ["README.md", "ARCHITECTURE.md", "CHANGELOG.md"].iter().map(|f| root.join(f)).collect();
    for e in std::fs::read_dir(root.join("docs")).unwrap().flatten() {
        if e.path().extension().is_some_and(|x| x == "md") {
            v.push(e.path());
        }
    }
    v
}

/// Repository paths a text cites: tokens that start with one of the
/// repository's top-level folders, cut at the first character that cannot
/// be part of a path (a test id's `::`, punctuation, a closing quote).
fn cited_paths(text: &str) -> Vec<String> {
    const ROOTS: [&str; 7] = ["docs/", "examples/", "tests/", "src/", "crates/", "deploy/", "benches/"];
    let mut out = Vec::new();
    for (i, _) in text.char_indices() {
        let rest = &text[i..];
        let Some(root) = ROOTS.iter().find(|r| rest.starts_with(**r)) else { continue };
        // Only at the start of a token: not inside another path or word.
        let prev = text[..i].chars().next_back();
        if prev.is_some_and(|c| c.is_alphanumeric() || c == '/' || c == '_' || c == '.' || c == '-') {
            continue;
        }
        let end = rest
            .char_indices()
            .find(|(_, c)| !(c.is_alphanumeric() || matches!(c, '/' | '_' | '.' | '-')))
            .map_or(rest.len(), |(k, _)| k);
        let path = rest[..end].trim_end_matches(['.', '/']);
        if path.len() > root.len() && !path.contains("..") {
            out.push(path.to_string());
        }
    }
    out
}

#[test]
fn every_file_the_docs_cite_exists() {
    let root = repo();
    let mut missing = Vec::new();
    for doc in doc_files() {
        let text = std::fs::read_to_string(&doc).unwrap();
        for p in cited_paths(&text) {
            // A path is relative to the repository, to the doc's folder, or
            // (where a doc describes the optics crate) to that crate.
            let here = doc.parent().unwrap().join(&p);
            let optics = root.join("crates/windshield_optics").join(&p);
            if !root.join(&p).exists() && !here.exists() && !optics.exists() {
                missing.push(format!("{}: {p}", doc.strip_prefix(&root).unwrap().display()));
            }
        }
    }
    assert!(missing.is_empty(), "cited files that do not exist:\n{}", missing.join("\n"));
}

#[test]
fn the_path_finder_finds_paths_and_only_paths() {
    let found = cited_paths("see docs/ACCURACY.md, (tests/ecs.rs::a_test) and `src/maths/`; not mydocs/x or a/docs/y.");
    assert_eq!(found, ["docs/ACCURACY.md", "tests/ecs.rs", "src/maths"]);
}

#[test]
fn the_command_line_reference_lists_every_flag() {
    let doc = std::fs::read_to_string(repo().join("docs/CLI.md")).unwrap();
    let mut missing = Vec::new();
    for cmd in ["psf", "mask", "straylight", "trace", "bench", "accuracy", "bake"] {
        let help = Command::new(env!("CARGO_BIN_EXE_windshield-optics")).args([cmd, "--help"]).output().unwrap();
        let help = String::from_utf8(help.stdout).unwrap();
        assert!(doc.contains(&format!("### `{cmd}`")), "docs/CLI.md has no section for {cmd}");
        for flag in help.split_whitespace().filter(|w| w.starts_with("--") && w.len() > 2) {
            let flag = flag.trim_end_matches([',', '.', ':', ')']);
            if !doc.contains(flag) {
                missing.push(format!("{cmd} {flag}"));
            }
        }
    }
    assert!(missing.is_empty(), "flags missing from docs/CLI.md: {missing:?}");
}

#[test]
fn the_readme_app_is_the_minimal_example() {
    // The README's code block must be what `examples/minimal.rs` compiles,
    // so the app a newcomer copies is one the build checks.
    let readme = std::fs::read_to_string(repo().join("README.md")).unwrap();
    let start = readme.find("```rust\n").expect("a rust block in the README") + "```rust\n".len();
    let code = &readme[start..start + readme[start..].find("```").unwrap()];
    let example = std::fs::read_to_string(repo().join("examples/minimal.rs")).unwrap();
    let body: String =
        example.lines().skip_while(|l| l.starts_with("//!") || l.is_empty()).map(|l| format!("{l}\n")).collect();
    assert_eq!(body, code, "examples/minimal.rs differs from the README's app");
}
