//! Reading the crate's RON files (hand, calibration, servo configuration, simulator scenario,
//! keyboard layout): how optional fields may be written, and a parse error as a line, a
//! column and a message. Each layer's error carries these three with the name of its file.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// How a file may write an optional field.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Optionals {
    /// As `Some(value)` only (RON's default).
    Wrapped,
    /// Bare (`baud: 57600`, as people write them) or as `Some(value)`; written bare.
    Bare,
}

/// A RON text that did not parse (or is not text): where, 1-based, and why.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("line {line}, column {column}: {message}")]
pub struct RonError {
    /// 1-based line.
    pub line: usize,
    /// 1-based column.
    pub column: usize,
    /// What RON (or the UTF-8 check) found wrong.
    pub message: String,
}

impl RonError {
    /// The error as found in the file at `path`.
    pub fn in_file(self, path: &Path) -> FileParseError {
        FileParseError { path: path.to_owned(), line: self.line, column: self.column, message: self.message }
    }
}

/// A RON file that did not parse: the file, where (1-based) and why; the calibration and
/// configuration layers carry it as their `Parse` error.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{}:{line}:{column}: {message}", path.display())]
pub struct FileParseError {
    /// The file.
    pub path: PathBuf,
    /// 1-based line.
    pub line: usize,
    /// 1-based column.
    pub column: usize,
    /// What RON (or the UTF-8 check) found wrong.
    pub message: String,
}

impl From<ron::error::SpannedError> for RonError {
    fn from(e: ron::error::SpannedError) -> Self {
        RonError { line: e.position.line, column: e.position.col, message: e.code.to_string() }
    }
}

/// The RON options that read (and write) optional fields as `optionals` says.
pub fn options(optionals: Optionals) -> ron::Options {
    match optionals {
        Optionals::Wrapped => ron::Options::default(),
        Optionals::Bare => {
            ron::Options::default().with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
        }
    }
}

/// `text` as a `T`.
pub fn parse<T: DeserializeOwned>(text: &str, optionals: Optionals) -> Result<T, RonError> {
    Ok(options(optionals).from_str(text)?)
}

/// Raw file content as text: the first byte that is not UTF-8 is an error at its line and
/// column.
pub fn text(bytes: &[u8]) -> Result<&str, RonError> {
    std::str::from_utf8(bytes).map_err(|e| {
        let good = &bytes[..e.valid_up_to()];
        RonError {
            line: 1 + good.iter().filter(|&&b| b == b'\n').count(),
            column: 1 + good.iter().rev().take_while(|&&b| b != b'\n').count(),
            message: "not UTF-8 text".into(),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Servo {
        id: u8,
        #[serde(default)]
        baud: Option<u32>,
    }

    #[test]
    fn an_error_is_at_its_line_and_column() {
        let err = parse::<Servo>("(\n  id: 1,\n  colour: 2,\n)", Optionals::Wrapped).unwrap_err();
        assert_eq!((err.line, err.column), (3, 9), "{err}");
        assert!(err.message.contains("colour"), "{err}");
        assert!(err.to_string().starts_with("line 3, column 9: "), "{err}");
    }

    #[test]
    fn optional_fields_are_bare_only_when_the_file_allows_it() {
        let bare = "(id: 1, baud: 57600)";
        assert_eq!(parse::<Servo>(bare, Optionals::Bare).unwrap(), Servo { id: 1, baud: Some(57600) });
        assert!(parse::<Servo>(bare, Optionals::Wrapped).is_err());
        let wrapped = "(id: 1, baud: Some(57600))";
        assert_eq!(parse::<Servo>(wrapped, Optionals::Wrapped).unwrap().baud, Some(57600));
        assert_eq!(parse::<Servo>(wrapped, Optionals::Bare).unwrap().baud, Some(57600));
    }

    #[test]
    fn bytes_that_are_not_utf8_are_an_error_at_their_place() {
        assert_eq!(text(b"(id: 1)").unwrap(), "(id: 1)");
        let err = text(b"(\n id: \xff)").unwrap_err();
        assert_eq!((err.line, err.column, err.message.as_str()), (2, 6, "not UTF-8 text"));
    }
}
