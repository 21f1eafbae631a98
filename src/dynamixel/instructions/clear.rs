//! Clear (0x10): reset the multi-turn revolution count (Present Position comes back
//! within one turn; only while stopped, else Result Fail), or clear errors on devices
//! that support it. Never retried: a spool that moved between the two would lose turns.

/// What to clear.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ClearKind {
    /// `01 'DXL"'`: the multi-turn revolution count.
    MultiTurn,
    /// `02 'ERCL'`: latched errors, on devices that support it.
    Errors,
}

impl ClearKind {
    /// The five parameter bytes.
    pub fn params(self) -> [u8; 5] {
        match self {
            ClearKind::MultiTurn => [0x01, 0x44, 0x58, 0x4C, 0x22],
            ClearKind::Errors => [0x02, 0x45, 0x52, 0x43, 0x4C],
        }
    }
}

acknowledged! {
    /// Clear: the multi-turn count or latched errors of one servo.
    pub struct Clear {
        /// What to clear.
        pub kind: ClearKind,
    }
    code: 0x10, name: "Clear", retry_safe: false;

    fn params(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.kind.params());
    }
}
