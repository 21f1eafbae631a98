//! Factory Reset (0x06): the control table back to factory values, in one of three
//! modes. Never retried, and never broadcast in the reset-everything mode (servos
//! ignore that, and it would put every servo on ID 1).

use crate::dynamixel::error::ProtocolError;
use crate::dynamixel::packet::BROADCAST_ID;

/// What a factory reset keeps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ResetMode {
    /// Reset everything, ID and baud included (option 0xFF).
    All,
    /// Keep the ID (option 0x01).
    KeepId,
    /// Keep the ID and the baud rate (option 0x02).
    KeepIdAndBaud,
}

impl ResetMode {
    /// The option byte on the wire.
    pub fn option(self) -> u8 {
        match self {
            ResetMode::All => 0xFF,
            ResetMode::KeepId => 0x01,
            ResetMode::KeepIdAndBaud => 0x02,
        }
    }
}

acknowledged! {
    /// Factory Reset: one servo's control table back to factory values. Not broadcast
    /// with [`ResetMode::All`].
    pub struct FactoryReset {
        /// What the reset keeps.
        pub mode: ResetMode,
    }
    code: 0x06, name: "Factory Reset", retry_safe: false;

    fn check(&self) -> Result<(), ProtocolError> {
        if self.id == BROADCAST_ID && self.mode == ResetMode::All {
            return Err(ProtocolError::BroadcastNotAllowed { instruction: "Factory Reset of everything" });
        }
        Ok(())
    }
    fn params(&self, out: &mut Vec<u8>) {
        out.push(self.mode.option());
    }
    /// Protocol 1.0's Reset has no option: it always resets everything.
    fn params_v1(&self, _out: &mut Vec<u8>) -> Result<(), ProtocolError> {
        match self.mode {
            ResetMode::All => Ok(()),
            _ => Err(ProtocolError::Unsupported {
                instruction: "Factory Reset keeping ID or baud",
                protocol: 1,
            }),
        }
    }
}
