//! Checks that docs and code agree, in the manner of rust-analyzer's
//! `tidy.rs`. Run as `cargo xtask tidy` and as this crate's tests (so
//! `cargo test --workspace` runs them):
//!
//! - every decision id `D<n>` cited in `crates/`, `docs/`, `fuzz/`,
//!   `boards/`, `python/`, `bench/` or `xtask/` has an entry in
//!   `docs/decisions.md` (a heading `### D<n>. ...`), and the entries are
//!   numbered without gaps;
//! - the command grammar in the module docs of the CLI's `vocab` and its
//!   `GRAMMAR` help text name the same words, in the same order, as the
//!   `WORDS` the parser accepts (the parser's side is checked by a unit test
//!   in `vocab.rs` itself, which parses an example of every word).

use crate::util;
use anyhow::{bail, Context, Result};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Folders whose files may cite decisions.
const SCANNED: &[&str] = &[
    "crates", "docs", "fuzz", "boards", "python", "xtask", "bench",
];
/// Folders never scanned (build output, generated corpora).
const SKIPPED: &[&str] = &[
    "target",
    "corpus",
    "artifacts",
    ".venv",
    "__pycache__",
    "node_modules",
];

/// Runs every check and prints what fails.
pub fn run() -> Result<()> {
    let root = util::root();
    let mut failures = Vec::new();
    if let Err(e) = check_decisions(&root) {
        failures.push(format!("{e:#}"));
    }
    if let Err(e) = check_vocab(&root) {
        failures.push(format!("{e:#}"));
    }
    if failures.is_empty() {
        println!("tidy: decision ids and the command grammar agree with the code");
        Ok(())
    } else {
        bail!("tidy failed:\n{}", failures.join("\n"))
    }
}

/// The decision ids defined in `docs/decisions.md`.
pub fn defined_decisions(text: &str) -> BTreeSet<u32> {
    text.lines()
        .filter_map(|l| l.strip_prefix("### D"))
        .filter_map(|rest| {
            let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
            digits.parse().ok()
        })
        .collect()
}

/// Every `D<n>` in `text` that stands as a word of its own (not `3D`,
/// not `ID12`, not `D1a`).
pub fn cited_decisions(text: &str) -> BTreeSet<u32> {
    let bytes = text.as_bytes();
    let mut out = BTreeSet::new();
    for (i, &b) in bytes.iter().enumerate() {
        if b != b'D' {
            continue;
        }
        if i > 0 && is_word(bytes[i - 1]) {
            continue;
        }
        let digits: Vec<u8> = bytes[i + 1..]
            .iter()
            .copied()
            .take_while(u8::is_ascii_digit)
            .collect();
        if digits.is_empty() || digits.len() > 3 {
            continue;
        }
        if bytes.get(i + 1 + digits.len()).is_some_and(|&c| is_word(c)) {
            continue;
        }
        if let Ok(n) = std::str::from_utf8(&digits).unwrap_or("").parse() {
            out.insert(n);
        }
    }
    out
}

fn is_word(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_'
}

fn files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if path.is_dir() {
            if !SKIPPED.contains(&name.as_str()) && !name.starts_with('.') {
                files(&path, out);
            }
        } else {
            out.push(path);
        }
    }
}

fn check_decisions(root: &Path) -> Result<()> {
    let record = root.join("docs/decisions.md");
    let text = std::fs::read_to_string(&record)
        .with_context(|| format!("{} is missing: every D<n> cited needs it", record.display()))?;
    let defined = defined_decisions(&text);
    if defined.is_empty() {
        bail!("docs/decisions.md defines no decision (headings `### D<n>. ...`)");
    }
    let mut problems = Vec::new();
    let max = defined.iter().max().copied().unwrap_or(0);
    let gaps: Vec<u32> = (1..=max).filter(|n| !defined.contains(n)).collect();
    if !gaps.is_empty() {
        problems.push(format!("docs/decisions.md skips {}", list(&gaps)));
    }
    let mut missing: BTreeMap<u32, Vec<String>> = BTreeMap::new();
    let mut all = Vec::new();
    for dir in SCANNED {
        files(&root.join(dir), &mut all);
    }
    for path in all {
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue; // not text
        };
        for n in cited_decisions(&text) {
            if !defined.contains(&n) {
                let rel = path
                    .strip_prefix(root)
                    .unwrap_or(&path)
                    .display()
                    .to_string();
                missing.entry(n).or_default().push(rel);
            }
        }
    }
    for (n, where_) in missing {
        problems.push(format!(
            "D{n} is cited but not in docs/decisions.md: {}",
            where_.join(", ")
        ));
    }
    if problems.is_empty() {
        Ok(())
    } else {
        bail!("{}", problems.join("\n"))
    }
}

fn list(ns: &[u32]) -> String {
    ns.iter()
        .map(|n| format!("D{n}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The first word of each grammar line: lines that start with two spaces
/// (the help text) or none (the doc block) followed by a lowercase word and
/// a run of at least two spaces before the description.
fn grammar_words(block: &str) -> Vec<String> {
    block
        .lines()
        .map(str::trim_start)
        .filter(|l| l.contains("   "))
        .filter_map(|l| {
            let word: String = l
                .chars()
                .take_while(|c| c.is_ascii_lowercase() || *c == '-')
                .collect();
            (!word.is_empty() && l[word.len()..].starts_with(' ')).then_some(word)
        })
        .collect()
}

fn check_vocab(root: &Path) -> Result<()> {
    let path = root.join("crates/rover/src/vocab.rs");
    let src = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    // The ```text block of the module docs.
    let docs: Vec<&str> = src
        .lines()
        .filter_map(|l| l.strip_prefix("//!"))
        .map(|l| l.strip_prefix(' ').unwrap_or(l))
        .collect();
    let start = docs
        .iter()
        .position(|l| l.trim() == "```text")
        .context("vocab.rs docs have no ```text grammar block")?;
    let len = docs[start + 1..]
        .iter()
        .position(|l| l.trim() == "```")
        .context("unterminated grammar block")?;
    let doc_words = grammar_words(&docs[start + 1..start + 1 + len].join("\n"));
    // GRAMMAR, up to its first blank line.
    let g = src
        .split_once("pub const GRAMMAR: &str = \"")
        .context("no GRAMMAR in vocab.rs")?
        .1;
    let g = g.split_once("\";").context("unterminated GRAMMAR")?.0;
    let g = g.split("\n\n").next().unwrap_or(g);
    let help_words = grammar_words(g);
    // WORDS.
    let w = src
        .split_once("pub const WORDS: &[&str] = &[")
        .context("no WORDS in vocab.rs")?
        .1;
    let w = w.split_once("];").context("unterminated WORDS")?.0;
    let words: Vec<String> = w
        .split(',')
        .map(|s| s.trim().trim_matches('"').to_string())
        .filter(|s| !s.is_empty())
        .collect();
    let mut problems = Vec::new();
    if doc_words != words {
        problems.push(format!(
            "vocab.rs module docs list {doc_words:?}, the parser's WORDS are {words:?}"
        ));
    }
    if help_words != words {
        problems.push(format!(
            "vocab.rs GRAMMAR lists {help_words:?}, the parser's WORDS are {words:?}"
        ));
    }
    if problems.is_empty() {
        Ok(())
    } else {
        bail!("{}", problems.join("\n"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn citations_are_words_of_their_own() {
        let c =
            cited_decisions("per D7 and (D10/D12), D3. but not 3D, ID12, D1a, xD4, D_5 or D12345");
        assert_eq!(c.into_iter().collect::<Vec<_>>(), vec![3, 7, 10, 12]);
    }

    #[test]
    fn headings_define_decisions() {
        let d = defined_decisions("# x\n### D1. One\ntext D9\n### D2. Two\n## D3 no\n");
        assert_eq!(d.into_iter().collect::<Vec<_>>(), vec![1, 2]);
    }

    #[test]
    fn grammar_lines_give_their_first_word() {
        let w = grammar_words(
            "COMMAND vocabulary:\n  kill      stop\n  dead-zones A B   zones\nnot a line",
        );
        assert_eq!(w, vec!["kill", "dead-zones"]);
    }

    #[test]
    fn every_cited_decision_is_recorded() {
        check_decisions(&util::root()).unwrap();
    }

    #[test]
    fn vocab_docs_help_and_parser_agree() {
        check_vocab(&util::root()).unwrap();
    }
}
