//! The typing hand (the paper's section 4.2): a keyboard layout in the hand's frame, the
//! finger that types each key, and a press/release plan for a text.
//!
//! The layout is a RON file (`keyboards/*.ron`, strict): per key its label, the characters
//! it types, the point a fingertip strikes (mm, palm frame), its size, its press depth and
//! its standard touch-typing finger; and where each finger of the one robot hand rests.
//!
//! Two assignments of keys to fingers:
//! - [`Assignment::TouchTyping`]: the standard two-handed table in the layout (left little
//!   on `1 q a z`, ..., right index on `6 7 y u h j n m`, thumbs on space); keys of the
//!   other hand are reported as having no finger.
//! - [`Assignment::OneHandByPosition`] (what one robot hand uses): the thumb takes the keys
//!   touch typing gives a thumb; every other key goes to the finger whose home key is
//!   nearest to it sideways (in x, the hand frame's across-the-fingers axis), ties to the
//!   finger nearer the thumb. Whether the
//!   finger can reach it is the caller's reach check (fingertip IK), reported per key.
//!
//! The plan is a timeline of [`Phase`]s, each ending with every fingertip at a target:
//! approach (the typing finger to above its key, the previous one back to rest), press
//! (to `press_depth_mm` below the key top), hold, release (back above), and a final
//! return to rest. Each phase maps to one joint-space segment of a
//! [`Trajectory`](crate::control::trajectory::Trajectory) once the fingertips are
//! solved to joint angles.

use std::fmt;
use std::path::Path;

use glam::DVec3;

use crate::control::ControlError;

/// The digits of one hand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Deserialize, serde::Serialize)]
pub enum Digit {
    /// The thumb.
    Thumb,
    /// The index finger.
    Index,
    /// The middle finger.
    Middle,
    /// The ring finger.
    Ring,
    /// The little finger.
    Little,
}

impl Digit {
    /// Every digit, thumb first, in [`Digit::index`] order.
    pub const ALL: [Digit; 5] = [Digit::Thumb, Digit::Index, Digit::Middle, Digit::Ring, Digit::Little];

    /// Its index in per-digit arrays: thumb 0 to little 4.
    pub fn index(self) -> usize {
        self as usize
    }

    /// Its name as printed and written in files (`"thumb"`).
    pub fn name(self) -> &'static str {
        match self {
            Digit::Thumb => "thumb",
            Digit::Index => "index",
            Digit::Middle => "middle",
            Digit::Ring => "ring",
            Digit::Little => "little",
        }
    }
}

impl fmt::Display for Digit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Left or right hand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Deserialize, serde::Serialize)]
pub enum Side {
    /// The left hand.
    Left,
    /// The right hand.
    Right,
}

/// A finger of a two-handed typist: `(Left, Little)` in the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Deserialize, serde::Serialize)]
pub struct TouchFinger(pub Side, pub Digit);

/// One key.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Key {
    /// The key's name, unique in the layout (`"a"`, `"space"`).
    pub label: String,
    /// The characters this key types (without modifiers).
    pub chars: String,
    /// The point of the key top a fingertip strikes, in the hand's frame (mm).
    pub position_mm: DVec3,
    /// Key top size: (depth along y, width along x), mm.
    pub size_mm: (f64, f64),
    /// How far below the key top the fingertip goes to press it (mm).
    pub press_depth_mm: f64,
    /// The standard touch-typing finger.
    pub touch: TouchFinger,
}

/// Where one digit of the robot hand rests.
#[derive(Debug, Clone, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct HomeKey {
    /// The digit that rests there.
    pub digit: Digit,
    /// The label of the key it rests on.
    pub key: String,
}

/// A keyboard in the hand's frame.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct KeyboardLayout {
    /// The layout's name.
    pub name: String,
    /// Fingertip height above a key top between strokes (mm).
    pub hover_mm: f64,
    /// The robot hand's resting keys: all four fingers, optionally the thumb.
    pub home: Vec<HomeKey>,
    /// Every key of the layout.
    pub keys: Vec<Key>,
}

impl KeyboardLayout {
    /// Parses and checks a layout; `source_name` (a path) is used in errors.
    pub fn from_ron_str(text: &str, source_name: &str) -> Result<Self, ControlError> {
        let layout: KeyboardLayout = crate::ron_file::parse(text, crate::ron_file::Optionals::Wrapped)
            .map_err(|e| ControlError::Layout {
                source_name: source_name.to_owned(),
                line: e.line,
                column: e.column,
                message: e.message,
            })?;
        layout
            .check()
            .map_err(|message| ControlError::BadLayout { source_name: source_name.to_owned(), message })?;
        Ok(layout)
    }

    /// Reads a layout file.
    pub fn load(path: &Path) -> Result<Self, ControlError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| ControlError::ReadFile { path: path.display().to_string(), source })?;
        Self::from_ron_str(&text, &path.display().to_string())
    }

    fn check(&self) -> Result<(), String> {
        if !(self.hover_mm.is_finite() && self.hover_mm > 0.0) {
            return Err(format!("hover_mm must be positive, got {}", self.hover_mm));
        }
        for (i, k) in self.keys.iter().enumerate() {
            let p = k.position_mm;
            if !p.is_finite() {
                return Err(format!("key `{}`: position_mm {p} is not finite", k.label));
            }
            let (d, w) = k.size_mm;
            if !(d.is_finite() && d > 0.0 && w.is_finite() && w > 0.0) {
                return Err(format!("key `{}`: size_mm ({d}, {w}) must be positive", k.label));
            }
            if !(k.press_depth_mm.is_finite() && k.press_depth_mm > 0.0) {
                return Err(format!(
                    "key `{}`: press_depth_mm must be positive, got {}",
                    k.label, k.press_depth_mm
                ));
            }
            if k.chars.is_empty() {
                return Err(format!("key `{}` types no characters", k.label));
            }
            if let Some(other) = self.keys[..i].iter().find(|o| o.label == k.label) {
                return Err(format!("key `{}` is given twice", other.label));
            }
            for c in k.chars.chars() {
                if let Some(other) = self.keys[..i].iter().find(|o| o.chars.contains(c)) {
                    return Err(format!(
                        "character {c:?} is typed by both `{}` and `{}`",
                        other.label, k.label
                    ));
                }
            }
        }
        for (i, h) in self.home.iter().enumerate() {
            if self.key(&h.key).is_none() {
                return Err(format!("home key `{}` of the {} is not a key of the layout", h.key, h.digit));
            }
            if self.home[..i].iter().any(|o| o.digit == h.digit) {
                return Err(format!("the {} has two home keys", h.digit));
            }
        }
        for d in [Digit::Index, Digit::Middle, Digit::Ring, Digit::Little] {
            if !self.home.iter().any(|h| h.digit == d) {
                return Err(format!("the {d} has no home key"));
            }
        }
        Ok(())
    }

    /// The key with this label.
    pub fn key(&self, label: &str) -> Option<&Key> {
        self.keys.iter().find(|k| k.label == label)
    }

    /// The key that types `c`.
    pub fn key_for(&self, c: char) -> Option<&Key> {
        self.keys.iter().find(|k| k.chars.contains(c))
    }

    /// The home key of `digit`, if it has one.
    pub fn home_key(&self, digit: Digit) -> Option<&Key> {
        self.home.iter().find(|h| h.digit == digit).and_then(|h| self.key(&h.key))
    }

    /// Where each fingertip rests: `hover_mm` above its home key (a digit without one, at
    /// the origin of the frame, which a reach check will report).
    pub fn rest_fingertips(&self) -> Fingertips {
        let mut out = Fingertips([DVec3::ZERO; 5]);
        for d in Digit::ALL {
            if let Some(k) = self.home_key(d) {
                out[d] = k.position_mm + DVec3::Z * self.hover_mm;
            }
        }
        out
    }

    /// The digit of the one robot hand that types `key` under `assignment`.
    pub fn digit_for(&self, key: &Key, assignment: Assignment) -> Option<Digit> {
        match assignment {
            Assignment::TouchTyping { hand } => (key.touch.0 == hand).then_some(key.touch.1),
            Assignment::OneHandByPosition | Assignment::OneHandWithinReach => {
                if key.touch.1 == Digit::Thumb {
                    return self.home_key(Digit::Thumb).map(|_| Digit::Thumb);
                }
                let mut best: Option<(f64, Digit)> = None;
                for d in [Digit::Index, Digit::Middle, Digit::Ring, Digit::Little] {
                    let Some(home) = self.home_key(d) else { continue };
                    let dist = (home.position_mm.x - key.position_mm.x).abs();
                    // Strictly nearer only: a tie stays with the finger nearer the thumb.
                    if best.map_or(true, |(nearest, _)| dist < nearest - 1e-9) {
                        best = Some((dist, d));
                    }
                }
                best.map(|(_, d)| d)
            }
        }
    }

    /// The fingers that could take `key` for one hand, nearest sideways first (home key
    /// distance in x, ties to the finger nearer the thumb); the thumb only for thumb keys.
    pub fn digits_by_sideways_distance(&self, key: &Key) -> Vec<Digit> {
        if key.touch.1 == Digit::Thumb {
            return self.home_key(Digit::Thumb).map(|_| Digit::Thumb).into_iter().collect();
        }
        let mut out: Vec<(f64, Digit)> = [Digit::Index, Digit::Middle, Digit::Ring, Digit::Little]
            .into_iter()
            .filter_map(|d| self.home_key(d).map(|h| ((h.position_mm.x - key.position_mm.x).abs(), d)))
            .collect();
        // Stable sort: equal distances keep thumb-side order.
        out.sort_by(|a, b| a.0.total_cmp(&b.0));
        out.into_iter().map(|(_, d)| d).collect()
    }
}

/// How keys are given to fingers (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Assignment {
    /// The standard table, for the hand on `hand`'s side.
    TouchTyping {
        /// The side of the typist this hand is.
        hand: Side,
    },
    /// One hand, each key to the finger whose home key is nearest sideways.
    OneHandByPosition,
    /// One hand, each key to the finger nearest it sideways that can reach it (needs a
    /// reach check; without one it is [`Assignment::OneHandByPosition`]).
    OneHandWithinReach,
}

impl Assignment {
    /// Its name as the front ends take it (`--assign nearest|reach|touch`).
    pub fn name(self) -> &'static str {
        match self {
            Assignment::TouchTyping { .. } => "touch",
            Assignment::OneHandByPosition => "nearest",
            Assignment::OneHandWithinReach => "reach",
        }
    }
}

/// A target per digit, indexed by [`Digit`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fingertips(pub [DVec3; 5]);

impl std::ops::Index<Digit> for Fingertips {
    type Output = DVec3;
    fn index(&self, d: Digit) -> &DVec3 {
        &self.0[d.index()]
    }
}

impl std::ops::IndexMut<Digit> for Fingertips {
    fn index_mut(&mut self, d: Digit) -> &mut DVec3 {
        &mut self.0[d.index()]
    }
}

/// Durations of the parts of one keystroke (s).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct StrokeTiming {
    /// Moving the typing finger to above its key (and the last one back to rest), in seconds.
    pub approach_s: f64,
    /// Pressing down to the press depth, in seconds.
    pub press_s: f64,
    /// May be zero (no hold phase).
    pub hold_s: f64,
    /// Lifting back above the key, in seconds.
    pub release_s: f64,
    /// The final return of every finger to rest, in seconds.
    pub return_s: f64,
}

impl Default for StrokeTiming {
    fn default() -> Self {
        Self { approach_s: 0.25, press_s: 0.08, hold_s: 0.05, release_s: 0.08, return_s: 0.3 }
    }
}

impl StrokeTiming {
    fn check(&self) -> Result<(), ControlError> {
        let parts = [
            ("approach time (s)", self.approach_s),
            ("press time (s)", self.press_s),
            ("release time (s)", self.release_s),
            ("return time (s)", self.return_s),
        ];
        for (what, value) in parts {
            if !(value.is_finite() && value > 0.0) {
                return Err(ControlError::NotPositive { what, value });
            }
        }
        if !(self.hold_s.is_finite() && self.hold_s >= 0.0) {
            return Err(ControlError::NotPositive { what: "hold time (s)", value: self.hold_s });
        }
        Ok(())
    }
}

/// One key typed.
#[derive(Debug, Clone, PartialEq)]
pub struct Stroke {
    /// Position of the character in the text (in characters).
    pub text_index: usize,
    /// The character.
    pub ch: char,
    /// The label of the key that types it.
    pub key: String,
    /// The digit that types it.
    pub digit: Digit,
    /// `hover_mm` above the strike point.
    pub above_mm: DVec3,
    /// The strike point on the key top, in the hand's frame (mm).
    pub surface_mm: DVec3,
    /// `press_depth_mm` below the strike point.
    pub pressed_mm: DVec3,
    /// Start of the approach.
    pub start_s: f64,
    /// When the fingertip is at the bottom of the press.
    pub pressed_at_s: f64,
    /// Back above the key.
    pub end_s: f64,
    /// The reach check's error for the worse of the above and pressed targets, if checked.
    pub reach_error_mm: Option<f64>,
}

impl fmt::Display for Stroke {
    /// One line of the typing report: key, finger, reach error, press time.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:<6} {:<6}", format!("{:?}", self.ch), self.digit.name())?;
        match self.reach_error_mm {
            Some(e) => write!(f, " reach error {e:5.1} mm")?,
            None => write!(f, " reach not checked")?,
        }
        write!(f, "  pressed at {:.3} s", self.pressed_at_s)
    }
}

/// Why a character of the text is not typed.
#[derive(Debug, Clone, PartialEq)]
pub enum SkipReason {
    /// No key of the layout types it.
    NoKey,
    /// The assignment gives the key to no finger of this hand.
    NoFinger {
        /// The key's label.
        key: String,
        /// The key's touch-typing finger.
        touch: TouchFinger,
    },
    /// The finger cannot reach the key (reach error above the tolerance).
    Unreachable {
        /// The key's label.
        key: String,
        /// The digit the key was given to.
        digit: Digit,
        /// How far outside the digit's reach the key is, in mm.
        error_mm: f64,
    },
}

/// A character not typed, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Skipped {
    /// Position of the character in the text (in characters).
    pub text_index: usize,
    /// The character.
    pub ch: char,
    /// Why it is not typed.
    pub reason: SkipReason,
}

impl fmt::Display for Skipped {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "character {} ({:?}): ", self.text_index, self.ch)?;
        match &self.reason {
            SkipReason::NoKey => write!(f, "no key types it"),
            SkipReason::NoFinger { key, touch } => {
                write!(f, "key `{key}` belongs to the {:?} {} in touch typing", touch.0, touch.1)
            }
            SkipReason::Unreachable { key, digit, error_mm } => {
                write!(f, "key `{key}` is out of the {digit}'s reach by {error_mm:.1} mm")
            }
        }
    }
}

/// What a phase of the plan does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PhaseKind {
    /// The typing finger to above its key, the previous one back to rest.
    Approach,
    /// The typing finger down to the press depth.
    Press,
    /// The finger held at the bottom of the press.
    Hold,
    /// The finger back above the key.
    Release,
    /// Every finger back to rest (the plan's last phase).
    Return,
}

/// A span of the plan at the end of which every fingertip is at `fingertips_mm`.
#[derive(Debug, Clone, PartialEq)]
pub struct Phase {
    /// What the phase does.
    pub kind: PhaseKind,
    /// Index into [`TypingPlan::strokes`]; `None` for the final return.
    pub stroke: Option<usize>,
    /// When the phase starts, in seconds from the plan's start.
    pub start_s: f64,
    /// How long it lasts, in seconds.
    pub duration_s: f64,
    /// Every fingertip's target at the end of the phase, in the hand's frame (mm).
    pub fingertips_mm: Fingertips,
}

/// A text turned into fingertip targets over time.
#[derive(Debug, Clone, PartialEq)]
pub struct TypingPlan {
    /// Every fingertip's resting point, in the hand's frame (mm).
    pub rest_mm: Fingertips,
    /// The keys typed, in order.
    pub strokes: Vec<Stroke>,
    /// The timeline, in order, without gaps.
    pub phases: Vec<Phase>,
    /// The characters not typed, in text order.
    pub skipped: Vec<Skipped>,
    /// The plan's length, in seconds.
    pub duration_s: f64,
    /// How the keys were given to fingers.
    pub assignment: Assignment,
}

impl TypingPlan {
    /// How much of the text the plan types, and why the rest is left out.
    pub fn summary(&self) -> TypingSummary {
        let mut left_out: Vec<(SkipKind, Vec<char>)> = Vec::new();
        for s in &self.skipped {
            let kind = SkipKind::of(&s.reason);
            match left_out.iter_mut().find(|(k, _)| *k == kind) {
                Some((_, chars)) => chars.push(s.ch),
                None => left_out.push((kind, vec![s.ch])),
            }
        }
        TypingSummary {
            typed: self.strokes.len(),
            total: self.strokes.len() + self.skipped.len(),
            left_out,
            assignment: self.assignment,
        }
    }
}

/// The kind of a [`SkipReason`], without its evidence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SkipKind {
    /// No key of the layout types it.
    NoKey,
    /// The assignment gives the key to no finger of this hand.
    NoFinger,
    /// The finger cannot reach the key.
    Unreachable,
}

impl SkipKind {
    /// The kind of `reason`.
    pub fn of(reason: &SkipReason) -> SkipKind {
        match reason {
            SkipReason::NoKey => SkipKind::NoKey,
            SkipReason::NoFinger { .. } => SkipKind::NoFinger,
            SkipReason::Unreachable { .. } => SkipKind::Unreachable,
        }
    }
}

/// How much of a text a plan types: `typed 16 of 19 keys; not typed: i o o (out of reach
/// with --assign nearest; try --assign reach)`.
#[derive(Debug, Clone, PartialEq)]
pub struct TypingSummary {
    /// Characters typed.
    pub typed: usize,
    /// Characters in the text.
    pub total: usize,
    /// The characters left out, by why, in the order first met.
    pub left_out: Vec<(SkipKind, Vec<char>)>,
    /// How the keys were given to fingers.
    pub assignment: Assignment,
}

impl TypingSummary {
    /// Whether every character is typed.
    pub fn complete(&self) -> bool {
        self.typed == self.total
    }

    /// Why `kind` left keys out under this assignment, and what to try.
    fn why(&self, kind: SkipKind) -> String {
        let reach = Assignment::OneHandWithinReach.name();
        let now = self.assignment.name();
        match (kind, self.assignment) {
            (SkipKind::NoKey, _) => "no key of the layout types them".into(),
            (SkipKind::NoFinger, _) => {
                format!("the other hand's keys in touch typing; try --assign {reach}")
            }
            (SkipKind::Unreachable, Assignment::OneHandWithinReach) => "out of every finger's reach".into(),
            (SkipKind::Unreachable, _) => format!("out of reach with --assign {now}; try --assign {reach}"),
        }
    }
}

impl fmt::Display for TypingSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "typed {} of {} keys", self.typed, self.total)?;
        if self.left_out.is_empty() {
            return Ok(());
        }
        let shown = |c: char| {
            if c.is_alphanumeric() || c.is_ascii_punctuation() {
                c.to_string()
            } else {
                format!("{c:?}")
            }
        };
        let groups: Vec<String> = self
            .left_out
            .iter()
            .map(|(kind, chars)| {
                let chars: Vec<String> = chars.iter().map(|&c| shown(c)).collect();
                format!("{} ({})", chars.join(" "), self.why(*kind))
            })
            .collect();
        write!(f, "; not typed: {}", groups.join("; "))
    }
}

/// How far a fingertip target lies outside what a digit can reach (0 when reachable):
/// the caller's fingertip IK. Closures `Fn(Digit, DVec3) -> f64` are reach checks.
pub trait FingertipReach {
    /// How far (mm) `target_mm` (in the hand's frame) lies outside what `digit` can reach; 0 when reachable.
    fn reach_error_mm(&self, digit: Digit, target_mm: DVec3) -> f64;

    /// The error for one keystroke, its above-key and pressed targets together (the
    /// worse of the two). By default each is checked alone; a hand that moves more than
    /// the finger for a key (a wrist) checks both from the one pose it keeps for the key.
    fn stroke_reach_error_mm(&self, digit: Digit, above_mm: DVec3, pressed_mm: DVec3) -> f64 {
        self.reach_error_mm(digit, above_mm).max(self.reach_error_mm(digit, pressed_mm))
    }
}

impl<F: Fn(Digit, DVec3) -> f64> FingertipReach for F {
    fn reach_error_mm(&self, digit: Digit, target_mm: DVec3) -> f64 {
        self(digit, target_mm)
    }
}

/// Plans `text` without a reach check.
pub fn plan_typing(
    layout: &KeyboardLayout,
    text: &str,
    assignment: Assignment,
    timing: &StrokeTiming,
) -> Result<TypingPlan, ControlError> {
    plan(layout, text, assignment, timing, None)
}

/// Plans `text`, leaving out (and reporting) keys whose targets `reach` puts more than
/// `tolerance_mm` out of reach.
pub fn plan_typing_within_reach(
    layout: &KeyboardLayout,
    text: &str,
    assignment: Assignment,
    timing: &StrokeTiming,
    reach: &dyn FingertipReach,
    tolerance_mm: f64,
) -> Result<TypingPlan, ControlError> {
    if !(tolerance_mm.is_finite() && tolerance_mm >= 0.0) {
        return Err(ControlError::NotPositive { what: "reach tolerance (mm)", value: tolerance_mm });
    }
    plan(layout, text, assignment, timing, Some((reach, tolerance_mm)))
}

fn plan(
    layout: &KeyboardLayout,
    text: &str,
    assignment: Assignment,
    timing: &StrokeTiming,
    reach: Option<(&dyn FingertipReach, f64)>,
) -> Result<TypingPlan, ControlError> {
    timing.check()?;
    let rest = layout.rest_fingertips();
    let mut now = rest;
    let mut t = 0.0;
    let mut strokes = Vec::new();
    let mut phases = Vec::new();
    let mut skipped = Vec::new();
    let mut previous: Option<Digit> = None;

    let push = |phases: &mut Vec<Phase>, kind, stroke, duration_s: f64, targets: Fingertips, t: &mut f64| {
        phases.push(Phase { kind, stroke, start_s: *t, duration_s, fingertips_mm: targets });
        *t += duration_s;
    };

    for (text_index, ch) in text.chars().enumerate() {
        let Some(key) = layout.key_for(ch) else {
            skipped.push(Skipped { text_index, ch, reason: SkipReason::NoKey });
            continue;
        };
        let Some(digit) = layout.digit_for(key, assignment) else {
            let reason = SkipReason::NoFinger { key: key.label.clone(), touch: key.touch };
            skipped.push(Skipped { text_index, ch, reason });
            continue;
        };
        let surface_mm = key.position_mm;
        let above_mm = surface_mm + DVec3::Z * layout.hover_mm;
        let pressed_mm = surface_mm - DVec3::Z * key.press_depth_mm;
        let error_for = |r: &dyn FingertipReach, d: Digit| r.stroke_reach_error_mm(d, above_mm, pressed_mm);
        let mut digit = digit;
        let mut reach_error_mm = reach.map(|(r, _)| error_for(r, digit));
        if let (Assignment::OneHandWithinReach, Some((r, tolerance)), Some(first)) =
            (assignment, reach, reach_error_mm)
        {
            // The nearest finger that reaches the key; when none does, the report keeps the
            // nearest finger and its error.
            if first > tolerance {
                let other = layout
                    .digits_by_sideways_distance(key)
                    .into_iter()
                    .filter(|&d| d != digit)
                    .map(|d| (d, error_for(r, d)))
                    .find(|&(_, e)| e <= tolerance);
                if let Some((d, e)) = other {
                    digit = d;
                    reach_error_mm = Some(e);
                }
            }
        }
        if let (Some(error_mm), Some((_, tolerance))) = (reach_error_mm, reach) {
            if error_mm > tolerance {
                let reason = SkipReason::Unreachable { key: key.label.clone(), digit, error_mm };
                skipped.push(Skipped { text_index, ch, reason });
                continue;
            }
        }

        let index = strokes.len();
        let start_s = t;
        if let Some(p) = previous.filter(|&p| p != digit) {
            now[p] = rest[p];
        }
        now[digit] = above_mm;
        push(&mut phases, PhaseKind::Approach, Some(index), timing.approach_s, now, &mut t);
        now[digit] = pressed_mm;
        push(&mut phases, PhaseKind::Press, Some(index), timing.press_s, now, &mut t);
        let pressed_at_s = t;
        if timing.hold_s > 0.0 {
            push(&mut phases, PhaseKind::Hold, Some(index), timing.hold_s, now, &mut t);
        }
        now[digit] = above_mm;
        push(&mut phases, PhaseKind::Release, Some(index), timing.release_s, now, &mut t);
        strokes.push(Stroke {
            text_index,
            ch,
            key: key.label.clone(),
            digit,
            above_mm,
            surface_mm,
            pressed_mm,
            start_s,
            pressed_at_s,
            end_s: t,
            reach_error_mm,
        });
        previous = Some(digit);
    }
    if previous.is_some() {
        push(&mut phases, PhaseKind::Return, None, timing.return_s, rest, &mut t);
    }
    Ok(TypingPlan { rest_mm: rest, strokes, phases, skipped, duration_s: t, assignment })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::trajectory::Trajectory;

    const QWERTY: &str = include_str!("../../keyboards/qwerty.ron");

    fn qwerty() -> KeyboardLayout {
        KeyboardLayout::from_ron_str(QWERTY, "keyboards/qwerty.ron").unwrap()
    }

    #[test]
    fn the_shipped_qwerty_layout_parses_and_has_every_letter_digit_and_space() {
        let k = qwerty();
        for c in ('a'..='z').chain('0'..='9').chain(" ,./;'".chars()) {
            assert!(k.key_for(c).is_some(), "no key for {c:?}");
        }
        assert_eq!(k.keys.len(), 46);
        // Also through the file system, as `tendon type --keyboard` will read it.
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("keyboards/qwerty.ron");
        assert_eq!(KeyboardLayout::load(&path).unwrap(), k);
    }

    #[test]
    fn the_qwerty_geometry_has_a_19_mm_pitch_and_the_standard_stagger() {
        let k = qwerty();
        let at = |l: &str| k.key(l).unwrap().position_mm;
        for row in ["1234567890", "qwertyuiop", "asdfghjkl", "zxcvbnm"] {
            let keys: Vec<String> = row.chars().map(String::from).collect();
            for pair in keys.windows(2) {
                let d = at(&pair[1]) - at(&pair[0]);
                assert!((d.x - 19.0).abs() < 1e-9 && d.y == 0.0 && d.z == 0.0, "{pair:?}: {d}");
            }
        }
        // Rows step away from the wrist (+y, distal).
        assert!((at("q").y - at("a").y - 19.0).abs() < 1e-9);
        assert!((at("a").y - at("z").y - 19.0).abs() < 1e-9);
        // Stagger: q is a quarter key toward the thumb (-x) of a, z half a key away from it.
        assert!((at("a").x - at("q").x - 0.25 * 19.0).abs() < 1e-9);
        assert!((at("z").x - at("a").x - 0.5 * 19.0).abs() < 1e-9);
        // Key tops face the palm: below the MCPs (z = 0 in the robot hand).
        assert!(k.keys.iter().all(|key| key.position_mm.z == -40.0));
        // The home keys sit near their fingers' MCPs sideways (robot hand: index -32.4,
        // middle -9, ring +13.2, little +35.4 in x).
        for (label, mcp_x) in [("f", -32.4), ("g", -9.0), ("h", 13.2), ("j", 35.4)] {
            assert!((at(label).x - mcp_x).abs() <= 8.0, "{label} at {}", at(label).x);
        }
    }

    #[test]
    fn the_touch_typing_table_is_the_standard_one() {
        let k = qwerty();
        let expect = [
            ("1qaz", Side::Left, Digit::Little),
            ("2wsx", Side::Left, Digit::Ring),
            ("3edc", Side::Left, Digit::Middle),
            ("45rtfgvb", Side::Left, Digit::Index),
            ("67yuhjnm", Side::Right, Digit::Index),
            ("8ik,", Side::Right, Digit::Middle),
            ("9ol.", Side::Right, Digit::Ring),
            ("0p;/", Side::Right, Digit::Little),
        ];
        for (chars, side, digit) in expect {
            for c in chars.chars() {
                assert_eq!(k.key_for(c).unwrap().touch, TouchFinger(side, digit), "{c:?}");
            }
        }
        assert_eq!(k.key_for(' ').unwrap().touch.1, Digit::Thumb);
        let right = Assignment::TouchTyping { hand: Side::Right };
        assert_eq!(k.digit_for(k.key("j").unwrap(), right), Some(Digit::Index));
        assert_eq!(k.digit_for(k.key("a").unwrap(), right), None);
    }

    #[test]
    fn one_hand_gives_each_key_to_the_finger_nearest_it_sideways() {
        let k = qwerty();
        let one = Assignment::OneHandByPosition;
        let cases = [
            ("f", Digit::Index),
            ("g", Digit::Middle),
            ("h", Digit::Ring),
            ("j", Digit::Little),
            ("a", Digit::Index),
            ("q", Digit::Index),
            ("t", Digit::Middle), // 0.25 key left of g
            ("y", Digit::Ring),
            ("b", Digit::Middle), // halfway between g and h: the finger nearer the thumb
            ("p", Digit::Little),
            ("space", Digit::Thumb),
        ];
        for (label, digit) in cases {
            assert_eq!(k.digit_for(k.key(label).unwrap(), one), Some(digit), "{label}");
        }
    }

    #[test]
    fn layout_errors_name_the_line_column_and_what_is_wrong() {
        let typo = QWERTY.replacen("hover_mm:", "hover:", 1);
        let err = KeyboardLayout::from_ron_str(&typo, "typo.ron").unwrap_err();
        let line = QWERTY.lines().position(|l| l.contains("hover_mm:")).unwrap() + 1;
        match &err {
            ControlError::Layout { source_name, line: l, column, message } => {
                assert_eq!(source_name, "typo.ron");
                assert_eq!(*l, line);
                assert!(*column > 1);
                assert!(message.contains("hover"), "{message}");
            }
            other => panic!("{other}"),
        }
        let cases = [
            (QWERTY.replacen("label: \"w\"", "label: \"q\"", 1), "key `q` is given twice"),
            (
                QWERTY.replacen("chars: \"w\"", "chars: \"q\"", 1),
                "character 'q' is typed by both `q` and `w`",
            ),
            (QWERTY.replacen("key: \"h\"", "key: \"ß\"", 1), "home key `ß` of the ring is not a key"),
            (QWERTY.replacen("(digit: Ring, key: \"h\"),", "", 1), "the ring has no home key"),
            (
                QWERTY.replacen("press_depth_mm: 3.5", "press_depth_mm: 0.0", 1),
                "press_depth_mm must be positive",
            ),
        ];
        // A layout's checks carry their reason as text (no variant each).
        for (text, expect) in cases {
            let err = KeyboardLayout::from_ron_str(&text, "bad.ron").unwrap_err();
            assert!(
                matches!(&err, ControlError::BadLayout { source_name, message }
                    if source_name == "bad.ron" && message.contains(expect)),
                "{err:?} does not say {expect:?}"
            );
        }
        let missing = KeyboardLayout::load(Path::new("/no/such/layout.ron")).unwrap_err();
        assert!(
            matches!(&missing, ControlError::ReadFile { path, source }
                if path == "/no/such/layout.ron" && source.kind() == std::io::ErrorKind::NotFound),
            "{missing:?}"
        );
    }

    #[test]
    fn a_plan_presses_each_key_with_its_finger_and_returns_the_others_to_rest() {
        let k = qwerty();
        let timing = StrokeTiming::default();
        let p = plan_typing(&k, "hello world", Assignment::OneHandByPosition, &timing).unwrap();
        assert!(p.skipped.is_empty(), "{:?}", p.skipped);
        let typed: String = p.strokes.iter().map(|s| s.ch).collect();
        assert_eq!(typed, "hello world");
        let per_stroke = timing.approach_s + timing.press_s + timing.hold_s + timing.release_s;
        assert!((p.duration_s - (11.0 * per_stroke + timing.return_s)).abs() < 1e-9);
        assert_eq!(p.phases.len(), 11 * 4 + 1);
        let mut t = 0.0;
        for ph in &p.phases {
            assert!((ph.start_s - t).abs() < 1e-12);
            t += ph.duration_s;
        }
        for (i, s) in p.strokes.iter().enumerate() {
            let key = k.key(&s.key).unwrap();
            assert_eq!(s.pressed_mm, key.position_mm - DVec3::Z * key.press_depth_mm);
            assert_eq!(s.above_mm, key.position_mm + DVec3::Z * k.hover_mm);
            let phases: Vec<&Phase> = p.phases.iter().filter(|ph| ph.stroke == Some(i)).collect();
            let kinds: Vec<PhaseKind> = phases.iter().map(|ph| ph.kind).collect();
            assert_eq!(kinds, [PhaseKind::Approach, PhaseKind::Press, PhaseKind::Hold, PhaseKind::Release]);
            assert_eq!(phases[1].fingertips_mm[s.digit], s.pressed_mm);
            assert!((s.pressed_at_s - (phases[1].start_s + phases[1].duration_s)).abs() < 1e-12);
            // While this key is pressed, every other finger is at rest.
            for d in Digit::ALL.into_iter().filter(|&d| d != s.digit) {
                assert_eq!(phases[1].fingertips_mm[d], p.rest_mm[d], "stroke {i} {d}");
            }
        }
        let space = &p.strokes[5];
        assert_eq!((space.ch, space.digit), (' ', Digit::Thumb));
        assert_eq!(p.phases.last().unwrap().fingertips_mm, p.rest_mm);
    }

    #[test]
    fn characters_without_a_key_or_a_finger_are_reported_and_left_out() {
        let k = qwerty();
        let p = plan_typing(&k, "Hé!h", Assignment::OneHandByPosition, &StrokeTiming::default()).unwrap();
        let reported: Vec<(usize, char)> = p.skipped.iter().map(|s| (s.text_index, s.ch)).collect();
        assert_eq!(reported, [(0, 'H'), (1, 'é'), (2, '!')]);
        assert!(p.skipped.iter().all(|s| s.reason == SkipReason::NoKey));
        assert_eq!(p.skipped[0].to_string(), "character 0 ('H'): no key types it");
        assert_eq!(p.strokes.len(), 1);
        assert_eq!(p.strokes[0].text_index, 3);

        let right = Assignment::TouchTyping { hand: Side::Right };
        let p = plan_typing(&k, "ja", right, &StrokeTiming::default()).unwrap();
        assert_eq!(p.strokes.len(), 1);
        assert_eq!(
            p.skipped[0].to_string(),
            "character 1 ('a'): key `a` belongs to the Left little in touch typing"
        );
        let empty = plan_typing(&k, "", right, &StrokeTiming::default()).unwrap();
        assert!(empty.phases.is_empty() && empty.duration_s == 0.0);
    }

    /// A stand-in for fingertip IK: a finger of `length` mm pivoting at its MCP (the robot
    /// hand's, in its frame), with a sideways reach of 25 mm either side.
    fn toy_reach(digit: Digit, target: DVec3) -> f64 {
        let (mcp, length) = match digit {
            Digit::Thumb => (DVec3::new(-40.0, 30.0, -10.0), 70.0),
            Digit::Index => (DVec3::new(-32.4, 61.8, 0.0), 87.0),
            Digit::Middle => (DVec3::new(-9.0, 64.0, 0.0), 93.0),
            Digit::Ring => (DVec3::new(13.2, 59.9, 0.0), 89.0),
            Digit::Little => (DVec3::new(35.4, 49.3, 0.0), 73.0),
        };
        let d = target - mcp;
        (d.length() - length).max(0.0) + (d.x.abs() - 25.0).max(0.0)
    }

    #[test]
    fn keys_out_of_reach_are_reported_with_the_reach_error_and_the_rest_typed() {
        let k = qwerty();
        let timing = StrokeTiming::default();
        let text = "the quick brown fox";
        let p = plan_typing_within_reach(&k, text, Assignment::OneHandByPosition, &timing, &toy_reach, 0.5)
            .unwrap();
        // Every character is either typed or reported, in order.
        let mut seen: Vec<usize> =
            p.strokes.iter().map(|s| s.text_index).chain(p.skipped.iter().map(|s| s.text_index)).collect();
        seen.sort_unstable();
        assert_eq!(seen, (0..text.chars().count()).collect::<Vec<_>>());
        for s in &p.strokes {
            assert!(s.reach_error_mm.unwrap() <= 0.5, "{s:?}");
        }
        for s in &p.skipped {
            let SkipReason::Unreachable { error_mm, .. } = s.reason else { panic!("{s}") };
            assert!(error_mm > 0.5);
        }
        let unreachable: String = p.skipped.iter().map(|s| s.ch).collect();
        // The little finger is too short for the top row (the paper's finding), and keys
        // more than 25 mm to the side of a finger are out of reach without a wrist.
        assert!(unreachable.contains('o') && unreachable.contains('q'), "{unreachable}");
        let typed: String = p.strokes.iter().map(|s| s.ch).collect();
        assert!(typed.contains('h') && typed.contains('b') && typed.contains(' '), "{typed}");
        let space = p.strokes.iter().find(|s| s.ch == ' ').unwrap();
        let line = space.to_string();
        assert!(line.starts_with("' '    thumb  reach error   0.0 mm  pressed at "), "{line}");
        let o = p.skipped.iter().find(|s| s.ch == 'o').unwrap();
        assert!(o.to_string().contains("key `o` is out of the little's reach by"), "{o}");
        assert!(plan_typing_within_reach(&k, text, Assignment::OneHandByPosition, &timing, &toy_reach, -1.0)
            .is_err());
    }

    /// Reach errors (mm): the little finger cannot reach the top row; the ring reaches
    /// everything but `p`.
    fn little_misses_the_top_row(d: Digit, t: DVec3) -> f64 {
        match d {
            Digit::Little if t.y > 110.0 => 14.0,
            Digit::Ring if t.x > 80.0 => 7.0,
            Digit::Index | Digit::Middle => 30.0,
            _ => 0.0,
        }
    }

    /// `text` planned on QWERTY by `assignment` with [`little_misses_the_top_row`].
    fn top_row_plan(text: &str, assignment: Assignment) -> TypingPlan {
        let reach = little_misses_the_top_row;
        plan_typing_within_reach(&qwerty(), text, assignment, &StrokeTiming::default(), &reach, 0.5).unwrap()
    }

    #[test]
    fn within_reach_gives_a_key_to_the_nearest_finger_that_reaches_it_and_reports_the_rest() {
        let k = qwerty();
        let nearest = top_row_plan("ojop", Assignment::OneHandByPosition);
        let typed: String = nearest.strokes.iter().map(|s| s.ch).collect();
        assert_eq!(typed, "j");
        let p = top_row_plan("ojop", Assignment::OneHandWithinReach);
        let typed: Vec<(char, Digit)> = p.strokes.iter().map(|s| (s.ch, s.digit)).collect();
        assert_eq!(typed, [('o', Digit::Ring), ('j', Digit::Little), ('o', Digit::Ring)]);
        assert!(p.strokes.iter().all(|s| s.reach_error_mm == Some(0.0)));
        // `p`: no finger reaches it; the report names the nearest finger and its error.
        assert_eq!(p.skipped.len(), 1);
        assert_eq!(
            p.skipped[0].reason,
            SkipReason::Unreachable { key: "p".into(), digit: Digit::Little, error_mm: 14.0 }
        );
        assert_eq!(
            k.digits_by_sideways_distance(k.key("o").unwrap()),
            [Digit::Little, Digit::Ring, Digit::Middle, Digit::Index]
        );
        assert_eq!(k.digits_by_sideways_distance(k.key("space").unwrap()), [Digit::Thumb]);
    }

    #[test]
    fn the_summary_counts_the_keys_typed_and_says_why_the_rest_are_not_and_what_to_try() {
        let k = qwerty();
        let timing = StrokeTiming::default();
        let nearest = top_row_plan("ojopé", Assignment::OneHandByPosition);
        let s = nearest.summary();
        assert_eq!((s.typed, s.total, s.complete()), (1, 5, false));
        assert_eq!(s.left_out, [(SkipKind::Unreachable, vec!['o', 'o', 'p']), (SkipKind::NoKey, vec!['é'])]);
        assert_eq!(
            s.to_string(),
            "typed 1 of 5 keys; not typed: o o p (out of reach with --assign nearest; try --assign reach); \
             é (no key of the layout types them)"
        );
        let within = top_row_plan("ojop", Assignment::OneHandWithinReach);
        assert_eq!(
            within.summary().to_string(),
            "typed 3 of 4 keys; not typed: p (out of every finger's reach)"
        );
        let all = plan_typing(&k, "hello world", Assignment::OneHandByPosition, &timing).unwrap().summary();
        assert!(all.complete());
        assert_eq!(all.to_string(), "typed 11 of 11 keys");
        let touch = plan_typing(&k, "ja", Assignment::TouchTyping { hand: Side::Right }, &timing).unwrap();
        assert_eq!(
            touch.summary().to_string(),
            "typed 1 of 2 keys; not typed: a (the other hand's keys in touch typing; try --assign reach)"
        );
        let none = top_row_plan("pp", Assignment::OneHandByPosition);
        assert_eq!(none.summary().typed, 0);
    }

    #[test]
    fn a_keystroke_is_checked_as_its_two_targets_together() {
        // Each target alone in reach, not both from one pose (a wrist that would have to
        // move between the approach and the press): the key is reported.
        struct OnePoseEach;
        impl FingertipReach for OnePoseEach {
            fn reach_error_mm(&self, _: Digit, _: DVec3) -> f64 {
                0.0
            }
            fn stroke_reach_error_mm(&self, d: Digit, above: DVec3, pressed: DVec3) -> f64 {
                if d == Digit::Little {
                    (above - pressed).length()
                } else {
                    0.0
                }
            }
        }
        let k = qwerty();
        let timing = StrokeTiming::default();
        let p = plan_typing_within_reach(&k, "jf", Assignment::OneHandByPosition, &timing, &OnePoseEach, 0.5)
            .unwrap();
        let typed: String = p.strokes.iter().map(|s| s.ch).collect();
        assert_eq!(typed, "f");
        let j = k.key("j").unwrap();
        let expect = k.hover_mm + j.press_depth_mm;
        assert!(
            matches!(&p.skipped[..], [Skipped { ch: 'j', reason: SkipReason::Unreachable { digit: Digit::Little, error_mm, .. }, .. }]
            if (*error_mm - expect).abs() < 1e-9),
            "{:?}",
            p.skipped
        );
    }

    #[test]
    fn every_phase_becomes_one_segment_of_a_joint_space_trajectory() {
        // Stand-in IK: the joint vector is the 15 fingertip coordinates.
        let solve = |f: &Fingertips| f.0.iter().flat_map(|v| v.to_array()).collect::<Vec<f64>>();
        let k = qwerty();
        let p = plan_typing(&k, "fgh", Assignment::OneHandByPosition, &StrokeTiming::default()).unwrap();
        let mut traj = Trajectory::new(solve(&p.rest_mm)).unwrap();
        for ph in &p.phases {
            traj.move_to(solve(&ph.fingertips_mm), ph.duration_s, format!("{:?}", ph.kind)).unwrap();
        }
        assert!((traj.duration_s() - p.duration_s).abs() < 1e-12);
        for s in &p.strokes {
            let q = traj.sample(s.pressed_at_s).position_rad;
            let tip = DVec3::from_slice(&q[s.digit.index() * 3..s.digit.index() * 3 + 3]);
            assert!((tip - s.pressed_mm).length() < 1e-9, "{} at {tip}", s.key);
        }
    }

    #[test]
    fn bad_timing_is_refused() {
        let k = qwerty();
        let bad = StrokeTiming { press_s: 0.0, ..Default::default() };
        assert!(matches!(
            plan_typing(&k, "f", Assignment::OneHandByPosition, &bad),
            Err(ControlError::NotPositive { what: "press time (s)", .. })
        ));
        let no_hold = StrokeTiming { hold_s: 0.0, ..Default::default() };
        let p = plan_typing(&k, "f", Assignment::OneHandByPosition, &no_hold).unwrap();
        assert_eq!(p.phases.len(), 4, "approach, press, release, return");
    }
}
