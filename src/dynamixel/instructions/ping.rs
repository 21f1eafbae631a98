//! Ping (0x01): is a servo there, and which model and firmware is it. Always answered,
//! whatever the Status Return Level. Broadcast ping is the driver's scan.

use super::{check_id, expect_status, Instruction, Protocol, Replies, ReplyLevel};
use crate::dynamixel::error::ProtocolError;

/// Ping one servo.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ping {
    /// The servo ID.
    pub id: u8,
}

/// A servo that answered a ping. Protocol 1.0 replies carry no model or firmware.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PingReply {
    /// The servo ID that answered.
    pub id: u8,
    /// A hardware error is latched (read Hardware Error Status).
    pub alert: bool,
    /// The model number (e.g. 1020 for XM430-W350); `None` in Protocol 1.0.
    pub model_number: Option<u16>,
    /// The firmware version; `None` in Protocol 1.0.
    pub firmware_version: Option<u8>,
}

impl PingReply {
    /// Parses the data of one ping status packet.
    pub fn from_status(
        id: u8,
        alert: bool,
        data: &[u8],
        protocol: Protocol,
    ) -> Result<PingReply, ProtocolError> {
        match (protocol, data) {
            (Protocol::V2, [lo, hi, fw]) => Ok(PingReply {
                id,
                alert,
                model_number: Some(u16::from_le_bytes([*lo, *hi])),
                firmware_version: Some(*fw),
            }),
            (Protocol::V1, []) => Ok(PingReply { id, alert, model_number: None, firmware_version: None }),
            _ => Err(ProtocolError::DataLength { id, expected: ping_len(protocol), actual: data.len() }),
        }
    }
}

fn ping_len(protocol: Protocol) -> usize {
    match protocol {
        Protocol::V1 => 0,
        Protocol::V2 => 3,
    }
}

impl Instruction for Ping {
    const CODE: u8 = 0x01;
    const NAME: &'static str = "Ping";
    const ANSWERED_AT: ReplyLevel = ReplyLevel::Ping;
    const RETRY_SAFE: bool = true;
    type Reply = PingReply;

    fn packet_id(&self) -> u8 {
        self.id
    }
    fn validate(&self) -> Result<(), ProtocolError> {
        check_id(self.id)
    }
    fn encode_params(&self, _out: &mut Vec<u8>) {}
    fn encode_params_v1(&self, _out: &mut Vec<u8>) -> Result<(), ProtocolError> {
        Ok(())
    }
    fn reply_count(&self) -> usize {
        1
    }
    fn expected_reply(&self, _index: usize, protocol: Protocol) -> (u8, usize) {
        (self.id, ping_len(protocol))
    }
    fn parse_reply(&self, replies: &Replies, protocol: Protocol) -> Result<PingReply, ProtocolError> {
        let s = expect_status(replies, 0, self.id, ping_len(protocol))?;
        PingReply::from_status(s.id, s.alert, s.data, protocol)
    }
}
