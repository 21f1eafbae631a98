//! Action (0x05): apply the writes registered by Reg Write; usually broadcast so many
//! servos start together. Never retried: a second Action after a lost reply finds no
//! registered write (Instruction Error) or applies a newer one.

use crate::dynamixel::error::ProtocolError;

acknowledged! {
    /// Action: apply the writes held by Reg Write.
    pub struct Action {}
    code: 0x05, name: "Action", retry_safe: false;

    fn params_v1(&self, _out: &mut Vec<u8>) -> Result<(), ProtocolError> {
        Ok(())
    }
}
