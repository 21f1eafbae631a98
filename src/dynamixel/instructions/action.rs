//! Action (0x05): apply the writes registered by Reg Write; usually broadcast so many
//! servos start together. Never retried: a second Action after a lost reply finds no
//! registered write (Instruction Error) or applies a newer one.

use super::Acknowledged;
use crate::dynamixel::error::ProtocolError;

/// Action: apply the writes held by Reg Write.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Action {
    /// The servo ID, or 254 to broadcast.
    pub id: u8,
}

impl Acknowledged for Action {
    const CODE: u8 = 0x05;
    const NAME: &'static str = "Action";
    const RETRY_SAFE: bool = false;

    fn id(&self) -> u8 {
        self.id
    }
    fn params_v1(&self, _out: &mut Vec<u8>) -> Result<(), ProtocolError> {
        Ok(())
    }
}
