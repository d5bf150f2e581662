//! Reading bytes written as hex on a command line.
//!
//! People copy frames from many places, so the reader is lenient about the
//! separators and strict about the digits:
//!
//! - bytes may be written `0xEF 0xBE`, `EF BE`, `EFBE` or `0xEFBE`, in upper
//!   or lower case, across one or many arguments (an argument may hold
//!   spaces, as when a whole frame is pasted inside quotes);
//! - commas and any whitespace separate tokens;
//! - every token must hold an even number of hex digits after its optional
//!   `0x`: `0x5` or `ABC` is an error, never guessed at.
//!
//! ```
//! use roverhat_cli::hex;
//! assert_eq!(hex::parse(&["0xEF 0xbe", "ADDE,05"]).unwrap(), [0xEF, 0xBE, 0xAD, 0xDE, 0x05]);
//! assert!(hex::parse(&["0x5"]).is_err());
//! ```

use std::fmt;

/// Why some text is not a sequence of hex bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HexError {
    /// A token has a character that is not a hex digit.
    NotHex {
        /// The token as written.
        token: String,
    },
    /// A token has an odd number of hex digits.
    OddDigits {
        /// The token as written.
        token: String,
    },
    /// A token is a bare `0x` with no digits.
    Empty {
        /// The token as written.
        token: String,
    },
}

impl fmt::Display for HexError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            HexError::NotHex { token } => write!(f, "'{token}' is not hex"),
            HexError::OddDigits { token } => write!(
                f,
                "'{token}' has an odd number of hex digits (write each byte as two digits, e.g. 0x05)"
            ),
            HexError::Empty { token } => write!(f, "'{token}' has no hex digits"),
        }
    }
}

impl std::error::Error for HexError {}

/// Reads every byte written in `args`, in order.
///
/// # Errors
/// [`HexError`] naming the first bad token.
pub fn parse<S: AsRef<str>>(args: &[S]) -> Result<Vec<u8>, HexError> {
    let mut out = Vec::new();
    for arg in args {
        for token in arg
            .as_ref()
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|t| !t.is_empty())
        {
            parse_token(token, &mut out)?;
        }
    }
    Ok(out)
}

fn parse_token(token: &str, out: &mut Vec<u8>) -> Result<(), HexError> {
    let digits = token
        .strip_prefix("0x")
        .or_else(|| token.strip_prefix("0X"))
        .unwrap_or(token);
    if digits.is_empty() {
        return Err(HexError::Empty {
            token: token.to_owned(),
        });
    }
    if !digits.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(HexError::NotHex {
            token: token.to_owned(),
        });
    }
    if !digits.len().is_multiple_of(2) {
        return Err(HexError::OddDigits {
            token: token.to_owned(),
        });
    }
    for pair in digits.as_bytes().chunks(2) {
        let text = std::str::from_utf8(pair).map_err(|_| HexError::NotHex {
            token: token.to_owned(),
        })?;
        let byte = u8::from_str_radix(text, 16).map_err(|_| HexError::NotHex {
            token: token.to_owned(),
        })?;
        out.push(byte);
    }
    Ok(())
}

/// Formats bytes in the vendor guide's notation: `0xEF 0xBE ...`.
#[must_use]
pub fn guide_notation(bytes: &[u8]) -> String {
    join(bytes, "0x")
}

/// Formats bytes as upper-case pairs separated by spaces: `EF BE ...`.
#[must_use]
pub fn plain(bytes: &[u8]) -> String {
    join(bytes, "")
}

fn join(bytes: &[u8], prefix: &str) -> String {
    bytes
        .iter()
        .map(|b| format!("{prefix}{b:02X}"))
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepted_spellings() {
        let want = vec![0xEF, 0xBE, 0xAD, 0xDE];
        let cases: &[&[&str]] = &[
            &["0xEF", "0xBE", "0xAD", "0xDE"],
            &["EF", "BE", "AD", "DE"],
            &["efbeadde"],
            &["EFBEADDE"],
            &["0xEF 0xBE 0xAD 0xDE"],
            &["0xEF,0xBE, 0xAD ,0xDE"],
            &["0XEFBE", "ad de"],
            &["  EF\tBE\nAD DE  "],
            &["EF", "", "BEADDE"],
        ];
        for args in cases {
            assert_eq!(parse(args).unwrap(), want, "{args:?}");
        }
        assert_eq!(parse::<&str>(&[]).unwrap(), Vec::<u8>::new());
    }

    #[test]
    fn rejected_tokens() {
        let cases: &[(&str, HexError)] = &[
            (
                "0x5",
                HexError::OddDigits {
                    token: "0x5".into(),
                },
            ),
            (
                "ABC",
                HexError::OddDigits {
                    token: "ABC".into(),
                },
            ),
            ("0x", HexError::Empty { token: "0x".into() }),
            (
                "0xG1",
                HexError::NotHex {
                    token: "0xG1".into(),
                },
            ),
            (
                "EF;BE",
                HexError::NotHex {
                    token: "EF;BE".into(),
                },
            ),
            ("+1", HexError::NotHex { token: "+1".into() }),
            (
                "é0",
                HexError::NotHex {
                    token: "é0".into()
                },
            ),
        ];
        for (text, err) in cases {
            assert_eq!(parse(&["EF", text]).unwrap_err(), *err, "{text}");
        }
    }

    #[test]
    fn formatting() {
        assert_eq!(guide_notation(&[0xEF, 0x05]), "0xEF 0x05");
        assert_eq!(plain(&[0xEF, 0x05]), "EF 05");
        assert_eq!(guide_notation(&[]), "");
    }
}
