//! Errors of the hand layer: every one says where in the file (line, column) and which name.

use std::fmt;

use super::ranges::PhysicalRange;

/// A position in a hand file (1-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FilePos {
    pub line: usize,
    pub column: usize,
}

impl fmt::Display for FilePos {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}, column {}", self.line, self.column)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum HandError {
    #[error("cannot read hand file {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{at}: {message}")]
    Parse { at: FilePos, message: String },
    #[error("{at}: duplicate {what} name `{name}`")]
    DuplicateName { at: FilePos, what: &'static str, name: String },
    #[error("{at}: joint `{joint}` has min {min_deg} deg > max {max_deg} deg")]
    LimitInverted { at: FilePos, joint: String, min_deg: f64, max_deg: f64 },
    #[error("{at}: tendon `{tendon}` has min length {min_mm} mm > max {max_mm} mm")]
    LengthLimitInverted { at: FilePos, tendon: String, min_mm: f64, max_mm: f64 },
    #[error("{at}: tendon `{tendon}` names body `{body}`, which does not exist (bodies: {known})")]
    UnknownBody { at: FilePos, tendon: String, body: String, known: String },
    #[error("{at}: `{owner}` names joint `{joint}`, which does not exist (joints: {known})")]
    UnknownJoint { at: FilePos, owner: String, joint: String, known: String },
    #[error("{at}: tendon `{tendon}` crosses no joint")]
    CrossesNoJoint { at: FilePos, tendon: String },
    #[error(
        "{at}: tendon `{tendon}` crosses joints of more than one chain ({chains}); \
         tendons coupling chains are not supported"
    )]
    CouplesChains { at: FilePos, tendon: String, chains: String },
    #[error("{at}: `{name}`: {problem}")]
    Invalid { at: FilePos, name: String, problem: String },
    /// A number outside the range that makes physical sense for its field.
    #[error("{at}: `{name}`: {field} {} is outside {range}", super::ranges::readable(.value))]
    OutOfRange { at: FilePos, name: String, field: &'static str, value: f64, range: PhysicalRange },
    /// A hand name that would not stay one file name in `calib/<name>.ron`.
    #[error(
        "{at}: hand name `{name}` is not safe as a file name (the calibration is calib/<name>.ron): \
         use 1 to {max_len} letters, digits, `-`, `_` and `.`, not starting with `.`",
        max_len = super::ranges::MAX_NAME_LEN
    )]
    UnsafeName { at: FilePos, name: String },
}

impl HandError {
    /// Where in the file the error is, when it refers to the file.
    pub fn position(&self) -> Option<FilePos> {
        match self {
            HandError::Io { .. } => None,
            HandError::Parse { at, .. }
            | HandError::DuplicateName { at, .. }
            | HandError::LimitInverted { at, .. }
            | HandError::LengthLimitInverted { at, .. }
            | HandError::UnknownBody { at, .. }
            | HandError::UnknownJoint { at, .. }
            | HandError::CrossesNoJoint { at, .. }
            | HandError::CouplesChains { at, .. }
            | HandError::Invalid { at, .. }
            | HandError::OutOfRange { at, .. }
            | HandError::UnsafeName { at, .. } => Some(*at),
        }
    }
}

/// Finds positions of quoted names in the source, so semantic errors found after parsing
/// can point at the text (serde keeps no spans).
pub(crate) struct Locator<'a> {
    source: &'a str,
}

impl<'a> Locator<'a> {
    pub(crate) fn new(source: &'a str) -> Self {
        Self { source }
    }

    /// Position of the `nth` (0-based) occurrence of `"name"` that follows `key:` (any
    /// whitespace between), or of the bare quoted string when `key` is empty.
    pub(crate) fn find(&self, key: &str, name: &str, nth: usize) -> FilePos {
        let quoted = format!("\"{name}\"");
        let mut seen = 0;
        let mut from = 0;
        while let Some(rel) = self.source[from..].find(&quoted) {
            let at = from + rel;
            from = at + quoted.len();
            if !key.is_empty() {
                let before = self.source[..at].trim_end();
                let Some(before) = before.strip_suffix(':') else { continue };
                if !before.trim_end().ends_with(key) {
                    continue;
                }
            }
            if seen == nth {
                return self.pos_of(at);
            }
            seen += 1;
        }
        // The name may be written with escapes; point at the start rather than nowhere.
        FilePos { line: 1, column: 1 }
    }

    fn pos_of(&self, offset: usize) -> FilePos {
        let before = &self.source[..offset];
        let line = before.matches('\n').count() + 1;
        let column = before.rfind('\n').map_or(offset, |nl| offset - nl - 1) + 1;
        FilePos { line, column }
    }
}
