//! Errors of the hand layer: every one says where in the file (line, column) and which name.

use std::fmt;

use super::ranges::PhysicalRange;

/// A position in a hand file (1-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FilePos {
    /// The line (1-based).
    pub line: usize,
    /// The column (1-based).
    pub column: usize,
}

impl fmt::Display for FilePos {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}, column {}", self.line, self.column)
    }
}

/// Errors of loading a hand file: each says where in the file and which name.
#[derive(Debug, thiserror::Error)]
pub enum HandError {
    /// The file could not be read.
    #[error("cannot read hand file {path}: {source}")]
    Io {
        /// The file's path.
        path: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid RON for the hand format.
    #[error("{at}: {message}")]
    Parse {
        /// Where the parser stopped.
        at: FilePos,
        /// The parser's message.
        message: String,
    },
    /// Two joints, bodies or tendons share a name.
    #[error("{at}: duplicate {what} name `{name}`")]
    DuplicateName {
        /// Where the second one is.
        at: FilePos,
        /// What kind of item (`"joint"`, `"tendon"`, ...).
        what: &'static str,
        /// The shared name.
        name: String,
    },
    /// A joint's lower limit lies above its upper one.
    #[error("{at}: joint `{joint}` has min {min_deg} deg > max {max_deg} deg")]
    LimitInverted {
        /// Where the joint is.
        at: FilePos,
        /// The joint's name.
        joint: String,
        /// Its lower limit, in degrees.
        min_deg: f64,
        /// Its upper limit, in degrees.
        max_deg: f64,
    },
    /// A tendon's shortest length lies above its longest.
    #[error("{at}: tendon `{tendon}` has min length {min_mm} mm > max {max_mm} mm")]
    LengthLimitInverted {
        /// Where the tendon is.
        at: FilePos,
        /// The tendon's name.
        tendon: String,
        /// Its shortest length, in mm.
        min_mm: f64,
        /// Its longest length, in mm.
        max_mm: f64,
    },
    /// A tendon is anchored to a body the hand does not have.
    #[error("{at}: tendon `{tendon}` names body `{body}`, which does not exist (bodies: {known})")]
    UnknownBody {
        /// Where the tendon is.
        at: FilePos,
        /// The tendon's name.
        tendon: String,
        /// The body it names.
        body: String,
        /// The hand's bodies, comma-separated.
        known: String,
    },
    /// A tendon or coupling names a joint the hand does not have.
    #[error("{at}: `{owner}` names joint `{joint}`, which does not exist (joints: {known})")]
    UnknownJoint {
        /// Where the name is.
        at: FilePos,
        /// The tendon or joint that names it.
        owner: String,
        /// The joint name given.
        joint: String,
        /// The hand's joints, comma-separated.
        known: String,
    },
    /// A tendon that crosses no joint (it could move nothing).
    #[error("{at}: tendon `{tendon}` crosses no joint")]
    CrossesNoJoint {
        /// Where the tendon is.
        at: FilePos,
        /// The tendon's name.
        tendon: String,
    },
    /// A tendon crossing joints of more than one chain (not supported).
    #[error(
        "{at}: tendon `{tendon}` crosses joints of more than one chain ({chains}); \
         tendons coupling chains are not supported"
    )]
    CouplesChains {
        /// Where the tendon is.
        at: FilePos,
        /// The tendon's name.
        tendon: String,
        /// The chains it crosses, comma-separated.
        chains: String,
    },
    /// A value that is wrong for a reason no other variant names.
    #[error("{at}: `{name}`: {problem}")]
    Invalid {
        /// Where it is.
        at: FilePos,
        /// The joint, body or tendon it belongs to.
        name: String,
        /// What is wrong.
        problem: String,
    },
    /// A number outside the range that makes physical sense for its field.
    #[error("{at}: `{name}`: {field} {} is outside {range}", super::ranges::readable(.value))]
    OutOfRange {
        /// Where the number is.
        at: FilePos,
        /// The joint, body or tendon it belongs to.
        name: String,
        /// The field's name in the file.
        field: &'static str,
        /// The number given.
        value: f64,
        /// The range it must lie in.
        range: PhysicalRange,
    },
    /// A hand name that would not stay one file name in `calib/<name>.ron`.
    #[error(
        "{at}: hand name `{name}` is not safe as a file name (the calibration is calib/<name>.ron): \
         use 1 to {max_len} letters, digits, `-`, `_` and `.`, not starting with `.`",
        max_len = super::ranges::MAX_NAME_LEN
    )]
    UnsafeName {
        /// Where the name is.
        at: FilePos,
        /// The name given.
        name: String,
    },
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
