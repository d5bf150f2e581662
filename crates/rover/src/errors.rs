//! How failures are told: the text on stderr kept short and free of Rust
//! notation, and under `--json` one object on stdout.
//!
//! Every failed command under `--json` ends with exactly one object on
//! stdout (usage errors from the argument parser included), with the kind
//! behind its exit status:
//!
//! | `kind` | `exit_code` | meaning |
//! |---|---|---|
//! | `device` | 1 | the device answered an error code |
//! | `invalid` | 1 | the input was read but is invalid (a damaged frame, a bad script line) |
//! | `usage` | 2 | the command line is wrong; nothing was sent |
//! | `transport` | 3 | the link failed |
//!
//! ```
//! let r = roverhat_cli::run(["rover", "--json", "throttle", "1=150"]);
//! assert_eq!(r.exit.code(), 2);
//! let v: serde_json::Value = serde_json::from_str(&r.stdout).unwrap();
//! assert_eq!(v["kind"], "usage");
//! assert_eq!(v["exit_code"], 2);
//! assert!(v["error"].as_str().unwrap().contains("-100 to 100"));
//! ```

use std::borrow::Cow;

use serde::Serialize;

use crate::Exit;

/// The longest argument echoed whole in a message; longer ones are cut.
pub const CLIP: usize = 64;

/// A word of a message longer than this is cut to [`CLIP`] characters
/// (what a user typed stays readable; a 30 KB argument does not come back).
const LONG_WORD: usize = 128;

/// `text` cut to [`CLIP`] characters with an ellipsis and its length.
///
/// ```
/// use roverhat_cli::errors::clip;
/// assert_eq!(clip("1=50"), "1=50");
/// let long = "9".repeat(1000);
/// assert_eq!(clip(&long), format!("{}... (1000 characters)", "9".repeat(64)));
/// ```
#[must_use]
pub fn clip(text: &str) -> Cow<'_, str> {
    let n = text.chars().count();
    if n <= CLIP {
        return Cow::Borrowed(text);
    }
    let head: String = text.chars().take(CLIP).collect();
    Cow::Owned(format!("{head}... ({n} characters)"))
}

/// A message made fit to print: Rust's range notation `a..=b` written
/// `a to b`, and every very long word cut ([`clip`]).
#[must_use]
pub fn tidy(text: &str) -> String {
    let text = text.replace("..=", " to ");
    if !text
        .split_whitespace()
        .any(|w| w.chars().count() > LONG_WORD)
    {
        return text;
    }
    let mut out = String::with_capacity(text.len().min(4096));
    let mut word = String::new();
    let flush = |word: &mut String, out: &mut String| {
        if word.chars().count() > LONG_WORD {
            let quote = word
                .chars()
                .last()
                .filter(|c| matches!(c, '\'' | '`' | '"' | ')' | ':' | ','));
            out.push_str(&clip(word));
            if let Some(q) = quote {
                out.push(q);
            }
        } else {
            out.push_str(word);
        }
        word.clear();
    };
    for c in text.chars() {
        if c.is_whitespace() {
            flush(&mut word, &mut out);
            out.push(c);
        } else {
            word.push(c);
        }
    }
    flush(&mut word, &mut out);
    out
}

/// The message and hint of an `error: ...` text as [`crate::Console`]
/// writes it (the failure's line, `hint: ...`; clap's `tip: ...`).
#[must_use]
pub fn error_of(text: &str) -> Option<(String, Option<String>)> {
    let rest = text.strip_prefix("error: ")?;
    let mut message = Vec::new();
    let mut hint = Vec::new();
    let mut in_message = true;
    for line in rest.lines() {
        let t = line.trim();
        if let Some(h) = t.strip_prefix("hint: ").or_else(|| t.strip_prefix("tip: ")) {
            hint.push(h.to_owned());
            in_message = false;
        } else if t.is_empty() || t.starts_with("Usage:") || t.starts_with("For more information") {
            in_message = false;
        } else if in_message {
            message.push(t.to_owned());
        }
    }
    let hint = (!hint.is_empty()).then(|| hint.join("; "));
    Some((message.join(" "), hint))
}

/// The kind of a failure with exit status `exit`, when nothing more is known.
#[must_use]
pub fn kind_of(exit: Exit) -> &'static str {
    match exit {
        Exit::Success => "ok",
        Exit::Invalid => "invalid",
        Exit::Usage => "usage",
        Exit::Transport => "transport",
    }
}

/// The kind of an SDK error.
#[must_use]
pub fn sdk_kind(e: &roverhat::Error) -> &'static str {
    match e.kind() {
        roverhat::ErrorKind::Device => "device",
        roverhat::ErrorKind::Usage => "usage",
        roverhat::ErrorKind::Transport => "transport",
    }
}

/// The one JSON object of a failure under `--json`.
#[derive(Debug, Serialize)]
pub struct FailureJson<'a> {
    /// Always `false`.
    pub ok: bool,
    /// `device`, `invalid`, `usage` or `transport`.
    pub kind: &'a str,
    /// The process's exit status.
    pub exit_code: u8,
    /// What went wrong.
    pub error: &'a str,
    /// What to try next.
    pub hint: Option<&'a str>,
}

/// The line (with its newline) of a failure with status `exit`.
#[must_use]
pub fn json_line(exit: Exit, kind: Option<&str>, message: &str, hint: Option<&str>) -> String {
    let v = FailureJson {
        ok: false,
        kind: kind.unwrap_or_else(|| kind_of(exit)),
        exit_code: exit.code(),
        error: message,
        hint,
    };
    format!("{}\n", crate::output::to_json(&v))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_words_are_cut_and_ranges_spelt_out() {
        let huge = format!(
            "error: invalid argument '1={}' for throttle",
            "9".repeat(30_000)
        );
        let t = tidy(&huge);
        assert!(t.len() < 200, "{t}");
        assert!(t.contains("(30004 characters)'"), "{t}");
        assert_eq!(tidy("PCT -100..=100"), "PCT -100 to 100");
        assert_eq!(tidy("a short line\n"), "a short line\n");
    }

    #[test]
    fn errors_are_split_into_message_and_hint() {
        let (m, h) = error_of("error: no response\nhint: run rover kill\n").unwrap();
        assert_eq!(m, "no response");
        assert_eq!(h.as_deref(), Some("run rover kill"));
        let clap = "error: unexpected argument '--x' found\n\n  tip: to pass '--x' as a value, use '-- --x'\n\nUsage: rover\n\nFor more information, try '--help'.\n";
        let (m, h) = error_of(clap).unwrap();
        assert_eq!(m, "unexpected argument '--x' found");
        assert!(h.unwrap().contains("-- --x"));
        assert!(error_of("note: x").is_none());
    }
}
