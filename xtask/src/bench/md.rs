//! Markdown pieces the sections are rendered from.

use std::fmt::Write;

/// The release `rover` as the report shows it.
pub const SHOWN_ROVER: &str = "\"${CARGO_TARGET_DIR:-target}\"/release/rover";
/// The release examples folder as the report shows it.
pub const SHOWN_EXAMPLES: &str = "\"${CARGO_TARGET_DIR:-target}\"/release/examples";

/// Column alignment.
#[derive(Clone, Copy, Debug)]
pub enum Align {
    /// Text.
    Left,
    /// Figures.
    Right,
}

/// A table: header, alignments and rows.
#[derive(Debug)]
pub struct Table {
    head: Vec<String>,
    align: Vec<Align>,
    rows: Vec<Vec<String>>,
}

impl Table {
    /// A table whose first column is text and the others figures.
    pub fn new(head: &[&str]) -> Self {
        let align = (0..head.len())
            .map(|i| if i == 0 { Align::Left } else { Align::Right })
            .collect();
        Self::aligned(head, align)
    }

    /// A table with the alignment of every column given.
    pub fn aligned(head: &[&str], align: Vec<Align>) -> Self {
        Self {
            head: head.iter().map(|h| (*h).to_string()).collect(),
            align,
            rows: Vec::new(),
        }
    }

    /// Adds a row.
    pub fn row<S: Into<String>>(&mut self, cells: impl IntoIterator<Item = S>) -> &mut Self {
        self.rows.push(cells.into_iter().map(Into::into).collect());
        self
    }

    /// The table as Markdown, a blank line after it.
    pub fn render(&self) -> String {
        let mut s = String::new();
        let line = |cells: &[String]| format!("| {} |\n", cells.join(" | "));
        s.push_str(&line(&self.head));
        let rule: Vec<String> = self
            .align
            .iter()
            .map(|a| match a {
                Align::Left => "---".to_string(),
                Align::Right => "---:".to_string(),
            })
            .collect();
        s.push_str(&format!("|{}|\n", rule.join("|")));
        for r in &self.rows {
            let mut r = r.clone();
            r.resize(self.head.len(), String::new());
            s.push_str(&line(&r));
        }
        s.push('\n');
        s
    }
}

/// Commands in a fenced `sh` block.
pub fn commands<S: AsRef<str>>(lines: &[S]) -> String {
    let mut s = String::from("```sh\n");
    for l in lines {
        let _ = writeln!(s, "{}", l.as_ref());
    }
    s.push_str("```\n\n");
    s
}

/// Program output, folded away.
pub fn details(summary: &str, text: &str) -> String {
    format!(
        "<details><summary>{summary}</summary>\n\n```text\n{}\n```\n\n</details>\n\n",
        text.trim_end()
    )
}

/// A paragraph, its words wrapped at 76 columns.
pub fn para(text: &str) -> String {
    let mut s = String::new();
    let mut col = 0;
    for word in text.split_whitespace() {
        if col > 0 && col + 1 + word.chars().count() > 76 {
            s.push('\n');
            col = 0;
        } else if col > 0 {
            s.push(' ');
            col += 1;
        }
        s.push_str(word);
        col += word.chars().count();
    }
    s.push_str("\n\n");
    s
}

/// `code`.
pub fn code(s: &str) -> String {
    format!("`{s}`")
}

/// A heading of a section.
pub fn heading(title: &str) -> String {
    format!("## {title}\n\n")
}

/// `v` with `d` decimals.
pub fn f(v: f64, d: usize) -> String {
    format!("{v:.d$}")
}

/// An optional figure with `d` decimals, or empty.
pub fn opt(v: Option<f64>, d: usize) -> String {
    v.map(|v| f(v, d)).unwrap_or_default()
}

/// Whether a goal is met, for the column beside the figure.
pub fn verdict(met: bool) -> &'static str {
    if met {
        "met"
    } else {
        "not met"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_pad_short_rows() {
        let mut t = Table::new(&["a", "b", "c"]);
        t.row(["x", "1"]);
        assert_eq!(
            t.render(),
            "| a | b | c |\n|---|---:|---:|\n| x | 1 |  |\n\n"
        );
    }

    #[test]
    fn blocks() {
        assert_eq!(commands(&["a", "b"]), "```sh\na\nb\n```\n\n");
        assert!(details("out", "x\n\n").contains("```text\nx\n```"));
        assert_eq!(f(1.26, 1), "1.3");
        assert_eq!(opt(None, 2), "");
        let p = para(&"word ".repeat(40));
        assert!(p.lines().all(|l| l.chars().count() <= 76));
        assert_eq!(p.split_whitespace().count(), 40);
        assert!(p.ends_with("word\n\n"));
    }
}
