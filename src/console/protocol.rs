//! The WebSocket messages of the console as serde structs: what `docs/console.md` writes,
//! once. Server to page: [`ServerMessage`]; page to server: [`Request`]. JSON objects
//! tagged by `"type"`; angles in degrees, lengths and positions in mm, tensions in N,
//! currents in mA, times in s.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// A chain of the hand, as the page groups sliders.
#[derive(Debug, Clone, Serialize)]
pub struct ChainInfo {
    /// The chain's (finger's) name.
    pub name: String,
    /// Its joints (global indices).
    pub joints: Vec<usize>,
    /// The abduction range narrowing with flexion, if the chain has one.
    pub abduction_limit: Option<AbductionInfo>,
    /// A joint that follows another, if the chain has one.
    pub coupling: Option<CouplingInfo>,
}

/// The abduction range scaled by `1 - k * clamp(flexion, 0, max) / max` (global indices).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct AbductionInfo {
    /// The abduction joint.
    pub abduction: usize,
    /// The flexion joint its range depends on.
    pub flexion: usize,
    /// The share of the range lost at full flexion.
    pub k: f64,
}

/// `follower = ratio * leader` (global indices).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct CouplingInfo {
    /// The joint that follows.
    pub follower: usize,
    /// The joint it follows.
    pub leader: usize,
    /// Its ratio.
    pub ratio: f64,
}

/// A joint and its range.
#[derive(Debug, Clone, Serialize)]
pub struct JointInfo {
    /// `chain.joint`.
    pub name: String,
    /// Its chain's index.
    pub chain: usize,
    /// Lower limit (deg).
    pub min_deg: f64,
    /// Upper limit (deg).
    pub max_deg: f64,
}

/// A tendon and its limits.
#[derive(Debug, Clone, Serialize)]
pub struct TendonInfo {
    /// The tendon's name.
    pub name: String,
    /// Its chain's index.
    pub chain: usize,
    /// The servo of its spool.
    pub servo_id: u8,
    /// Shortest length allowed (mm).
    pub min_mm: f64,
    /// Longest length allowed (mm).
    pub max_mm: f64,
    /// Its tension limit (N).
    pub tension_limit_n: f64,
}

/// The hand as `hello` describes it.
#[derive(Debug, Clone, Serialize)]
pub struct HandInfo {
    /// The hand's name.
    pub name: String,
    /// Its chains.
    pub chains: Vec<ChainInfo>,
    /// Its joints, in global order.
    pub joints: Vec<JointInfo>,
    /// Its tendons, in order.
    pub tendons: Vec<TendonInfo>,
    /// The poses the hand file names.
    pub poses: Vec<String>,
    /// Whether the hand has a wrist (typing moves it for far keys).
    pub has_wrist: bool,
}

/// A key of the drawn keyboard.
#[derive(Debug, Clone, Serialize)]
pub struct KeyInfo {
    /// The key's label.
    pub label: String,
    /// The key top's centre (mm, hand frame).
    pub center_mm: [f64; 3],
    /// Width and depth (mm).
    pub size_mm: [f64; 2],
}

/// The keyboard under the hand.
#[derive(Debug, Clone, Serialize)]
pub struct KeyboardInfo {
    /// The layout's name.
    pub layout: String,
    /// Its keys.
    pub keys: Vec<KeyInfo>,
}

/// The calibration a tendon uses.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationInfo {
    /// The tendon.
    pub tendon: String,
    /// The file (or what stands in for one).
    pub file: String,
    /// When it was measured (`""` when not known).
    pub date: String,
    /// Over what it was measured (`pty`, `serial`, `plant truth`, `nominal`).
    pub measured_over: String,
}

/// Loop statistics over the last cycles.
#[derive(Debug, Clone, Copy, Serialize, Default, PartialEq)]
pub struct LoopStats {
    /// Cycles per second.
    pub rate_hz: f64,
    /// Median cycle period (ms).
    pub p50_ms: f64,
    /// 99th percentile of the cycle period (ms).
    pub p99_ms: f64,
    /// Cycles since the console started.
    pub cycles: u64,
}

/// Points to draw the hand with.
#[derive(Debug, Clone, Serialize, Default)]
pub struct Figure {
    /// Per chain: the base, each joint, the fingertip (mm).
    pub chains: Vec<Vec<[f64; 3]>>,
    /// Per tendon: its routing points (mm).
    pub tendons: Vec<Vec<[f64; 3]>>,
}

/// The owner of control.
#[derive(Debug, Clone, Serialize, PartialEq, Eq)]
pub struct Owner {
    /// The owning client.
    pub client_id: u32,
    /// The name it gave.
    pub name: String,
}

/// What typing is doing.
#[derive(Debug, Clone, Serialize, Default)]
pub struct TypingInfo {
    /// The text being typed.
    pub text: String,
    /// The stroke now (index into the strokes).
    pub index: usize,
    /// The key it goes to.
    pub key: String,
    /// The finger that types it.
    pub finger: String,
    /// Keys pressed so far.
    pub pressed: Vec<String>,
    /// Keys of the text that no finger reaches.
    pub unreachable: Vec<String>,
}

/// A servo's safe state as read back.
#[derive(Debug, Clone, Serialize)]
pub struct SafeServoInfo {
    /// Its ID.
    pub id: u8,
    /// Torque Enable read back (`null`: no answer).
    pub torque_on: Option<bool>,
    /// Hardware Error Status, when non-zero.
    pub hardware_error: Option<u8>,
    /// Whether its Bus Watchdog still read tripped.
    pub watchdog: bool,
    /// Goal Current read back (mA), when torque is on.
    pub goal_current_ma: Option<f64>,
}

/// The `state` message.
#[derive(Debug, Clone, Serialize, Default)]
pub struct State {
    /// Loop time (s) since the console started.
    pub t_s: f64,
    /// Who holds control.
    pub owner: Option<Owner>,
    /// What drives the hand.
    pub mode: String,
    /// The hand is in its safe state and must be re-armed.
    pub estop: bool,
    /// Joint targets after the limits (deg).
    pub commanded_deg: Vec<f64>,
    /// Joint estimate from the spools (deg).
    pub estimated_deg: Vec<f64>,
    /// Tendon lengths commanded (mm).
    pub commanded_mm: Vec<f64>,
    /// Tendon lengths from the spools (mm).
    pub estimated_mm: Vec<f64>,
    /// Tensions from the currents (N).
    pub tension_n: Vec<f64>,
    /// Present currents (mA).
    pub current_ma: Vec<f64>,
    /// Commanded minus estimated length (mm).
    pub position_error_mm: Vec<f64>,
    /// Tension below the slack threshold.
    pub slack: Vec<bool>,
    /// Loop statistics.
    #[serde(rename = "loop")]
    pub loop_stats: LoopStats,
    /// The hand at the estimate.
    pub estimate: Figure,
    /// The hand at the command.
    pub commanded: Figure,
    /// Typing, if it goes on.
    pub typing: Option<TypingInfo>,
    /// Whether the session's commands are being recorded.
    pub recording: bool,
}

/// A server message (tagged by `type`).
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ServerMessage {
    /// Once, on connect.
    Hello {
        /// This client's id.
        client_id: u32,
        /// The hand.
        hand: HandInfo,
        /// The keyboard, if typing is possible.
        keyboard: Option<KeyboardInfo>,
        /// Where the bus is (`sim <scenario>`, `port <path> @ <baud>`).
        source: String,
        /// The calibration per tendon.
        calibration: Vec<CalibrationInfo>,
        /// The loop's rate (Hz).
        rate_hz: f64,
    },
    /// The live state.
    State(Box<State>),
    /// A fault as it happens.
    Fault {
        /// The servo.
        servo_id: Option<u8>,
        /// Its tendon.
        tendon: Option<String>,
        /// What happened.
        reason: String,
        /// What to do.
        hint: Option<String>,
    },
    /// The safe state, read back.
    Safe {
        /// Every servo read back safe.
        safe: bool,
        /// The text `tendon move` prints.
        report: String,
        /// Each servo.
        servos: Vec<SafeServoInfo>,
        /// From the E-STOP to the read-back (ms; 0 for a stop no E-STOP asked).
        elapsed_ms: f64,
        /// Who read it back: `loop` (at its next cycle) or `server` (the loop not answering).
        by: String,
    },
    /// The answer to `muscle_loss`, to every client: what can no longer be reached.
    Loss(crate::control::loss::LossReport),
    /// The answer to `fingertip`.
    Reach {
        /// The chain.
        chain: String,
        /// Whether the target was reached.
        reached: bool,
        /// Fingertip to target (mm).
        error_mm: f64,
        /// The joint at its limit that stops it, if any (the first of `joints_at_limit`).
        limiting_joint: Option<String>,
        /// Every joint of the chain at a limit in the pose it goes to.
        joints_at_limit: Vec<String>,
        /// The target (mm).
        target_mm: [f64; 3],
    },
    /// The answer to `take_control`.
    Control {
        /// Granted.
        granted: bool,
        /// Who holds control now.
        owner: Option<Owner>,
    },
    /// A request refused; nothing moved.
    Error {
        /// Why.
        message: String,
    },
}

impl ServerMessage {
    /// As JSON text.
    pub fn to_json(&self) -> String {
        // Serialising these plain structs cannot fail (no maps with non-string keys).
        serde_json::to_string(self).unwrap_or_else(|e| format!("{{\"type\":\"error\",\"message\":\"{e}\"}}"))
    }

    /// An `error` message.
    pub fn error(message: impl Into<String>) -> ServerMessage {
        ServerMessage::Error { message: message.into() }
    }
}

/// How muscle lengths are solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MuscleMode {
    /// The paper's puppet: one tendon, its joints in order.
    Puppet,
    /// Several tendons at once, the simultaneous solve.
    Multitask,
}

/// A page's request (tagged by `type`).
#[derive(Debug, Clone, Deserialize, PartialEq)]
// Requests without fields are `{}` variants: serde refuses unknown fields only in those.
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Request {
    /// Take control under `name`.
    TakeControl {
        /// Who (shown to the others).
        name: String,
    },
    /// Give control up.
    ReleaseControl {},
    /// Muscle lengths (mm) by tendon.
    Muscles {
        /// Puppet or multitask.
        mode: MuscleMode,
        /// Length per tendon (mm).
        lengths_mm: BTreeMap<String, f64>,
    },
    /// Joint angles (deg) by joint.
    Joints {
        /// Angle per joint (deg).
        deg: BTreeMap<String, f64>,
    },
    /// A pose of the hand file.
    Pose {
        /// Its name.
        name: String,
    },
    /// A fingertip target.
    Fingertip {
        /// The chain.
        chain: String,
        /// The target (mm, hand frame).
        target_mm: [f64; 3],
    },
    /// Type a text.
    Type {
        /// The text.
        text: String,
    },
    /// The safe state now.
    Estop {},
    /// Bring the hand up again.
    Rearm {},
    /// Tendons to drive without.
    MuscleLoss {
        /// Their names.
        without: Vec<String>,
    },
    /// Record the session's commands.
    Record {
        /// On or off.
        on: bool,
    },
}

impl Request {
    /// Whether the request moves the hand (only the owner may send it).
    pub fn moves_the_hand(&self) -> bool {
        !matches!(
            self,
            Request::TakeControl { .. }
                | Request::ReleaseControl {}
                | Request::Estop {}
                | Request::Record { .. }
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_parse_as_the_contract_writes_them() {
        let r: Request = serde_json::from_str(r#"{"type":"joints","deg":{"finger.pip":30}}"#).unwrap();
        assert!(matches!(r, Request::Joints { ref deg } if deg["finger.pip"] == 30.0));
        let r: Request =
            serde_json::from_str(r#"{"type":"muscles","mode":"puppet","lengths_mm":{"fdp":240.5}}"#).unwrap();
        assert!(matches!(r, Request::Muscles { mode: MuscleMode::Puppet, .. }));
        assert_eq!(serde_json::from_str::<Request>(r#"{"type":"estop"}"#).unwrap(), Request::Estop {});
        assert!(serde_json::from_str::<Request>(r#"{"type":"estop","x":1}"#).is_err());
        assert!(serde_json::from_str::<Request>(r#"{"type":"fly"}"#).is_err());
        let m =
            ServerMessage::Control { granted: false, owner: Some(Owner { client_id: 1, name: "a".into() }) };
        assert_eq!(m.to_json(), r#"{"type":"control","granted":false,"owner":{"client_id":1,"name":"a"}}"#);
    }
}
