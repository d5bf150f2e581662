//! Tab completion of `rover shell`'s words: the first word from the
//! shell's commands and the device vocabulary, later words from what that
//! command takes (`telemetry on|off`, `peripheral modi on|off`, motor
//! numbers for `throttle`, gain codes for `csa-gains`, `watch`'s options).
//!
//! ```
//! use roverhat_cli::cmd::shell::complete::complete;
//!
//! assert_eq!(complete("tel", 3), (0, vec!["telemetry ".to_owned()]));
//! assert_eq!(complete("telemetry o", 11), (10, vec!["off ".to_owned(), "on ".to_owned()]));
//! assert_eq!(complete("watch --r", 9), (6, vec!["--rate ".to_owned()]));
//! ```

use rustyline::completion::{Completer, Pair};
use rustyline::highlight::Highlighter;
use rustyline::hint::Hinter;
use rustyline::validate::Validator;
use rustyline::{Context, Helper};

use crate::vocab;

/// The shell's own commands, beside the device vocabulary.
pub const SHELL_WORDS: &[&str] = &["watch", "stop", "send", "help", "exit", "quit"];

/// What may follow `words` (the words before the one being written).
fn next_words(words: &[&str]) -> Vec<&'static str> {
    match words {
        [] => {
            let mut all: Vec<&'static str> = vocab::WORDS.to_vec();
            all.extend_from_slice(SHELL_WORDS);
            all
        }
        ["send", rest @ ..] => next_words(rest),
        ["help"] => {
            let mut all: Vec<&'static str> = vocab::WORDS.to_vec();
            all.push("watch");
            all
        }
        ["telemetry"] => vec!["on", "off"],
        ["peripheral"] => vec!["modi"],
        ["peripheral", "modi"] => vec!["on", "off"],
        ["throttle", ..] => vec!["1=", "2=", "3=", "4="],
        ["csa-gains", rest @ ..] if rest.len() < 4 => vec!["0", "1", "2", "3"],
        ["watch", ..] => vec!["--rate", "--count", "--duration", "stop"],
        _ => Vec::new(),
    }
}

/// The completions of the word that ends at `pos` in `line`: where it
/// starts and the candidates (sorted; a whole word ends with a space).
#[must_use]
pub fn complete(line: &str, pos: usize) -> (usize, Vec<String>) {
    let before = line.get(..pos).unwrap_or(line);
    let start = before.rfind(char::is_whitespace).map_or(0, |i| i + 1);
    let partial = before.get(start..).unwrap_or("");
    let words: Vec<&str> = before
        .get(..start)
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let mut found: Vec<String> = next_words(&words)
        .into_iter()
        .filter(|w| w.starts_with(partial))
        .map(|w| {
            if w.ends_with('=') {
                w.to_owned()
            } else {
                format!("{w} ")
            }
        })
        .collect();
    found.sort();
    found.dedup();
    (start, found)
}

/// The line editor's helper: completion only.
#[derive(Debug, Clone, Copy, Default)]
pub struct ShellHelper;

impl Completer for ShellHelper {
    type Candidate = Pair;

    fn complete(
        &self,
        line: &str,
        pos: usize,
        _ctx: &Context<'_>,
    ) -> rustyline::Result<(usize, Vec<Pair>)> {
        let (start, words) = complete(line, pos);
        Ok((
            start,
            words
                .into_iter()
                .map(|w| Pair {
                    display: w.trim_end().to_owned(),
                    replacement: w,
                })
                .collect(),
        ))
    }
}

impl Hinter for ShellHelper {
    type Hint = String;
}

impl Highlighter for ShellHelper {}

impl Validator for ShellHelper {}

impl Helper for ShellHelper {}

#[cfg(test)]
mod tests {
    use super::*;

    fn words(line: &str) -> Vec<String> {
        complete(line, line.len()).1
    }

    #[test]
    fn first_words_are_the_vocabulary_and_the_shell_commands() {
        let all = words("");
        for w in vocab::WORDS.iter().chain(SHELL_WORDS) {
            assert!(all.contains(&format!("{w} ")), "{w}");
        }
        assert_eq!(words("k"), ["kill "]);
        assert_eq!(words("w"), ["watch "]);
        assert_eq!(words("e"), ["exit "]);
        assert!(words("zz").is_empty());
    }

    #[test]
    fn later_words_follow_the_command() {
        assert_eq!(words("telemetry "), ["off ", "on "]);
        assert_eq!(words("peripheral "), ["modi "]);
        assert_eq!(words("peripheral modi o"), ["off ", "on "]);
        assert_eq!(words("throttle 1=50 "), ["1=", "2=", "3=", "4="]);
        assert_eq!(words("csa-gains 1 1 3 "), ["0 ", "1 ", "2 ", "3 "]);
        assert!(words("csa-gains 1 1 3 3 ").is_empty());
        assert_eq!(words("send tel"), ["telemetry "]);
        assert_eq!(
            words("watch "),
            ["--count ", "--duration ", "--rate ", "stop "]
        );
        assert!(words("kill ").is_empty());
        // The cursor inside the line: only what is before it counts.
        assert_eq!(complete("tel on", 3), (0, vec!["telemetry ".to_owned()]));
        // A position past the end or inside a character is harmless.
        assert_eq!(complete("é", 1).0, 0);
        assert_eq!(complete("kill", 99).1, ["kill "]);
    }
}
