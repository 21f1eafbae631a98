//! Sync Write (0x83): the same item, a different value for each servo, in one
//! broadcast packet; no servo answers. Encoding writes straight into the caller's
//! buffer, so a control loop that reuses it does not allocate.

use super::{check_ids, u8_field, v1_address, Instruction, Protocol, Replies, ReplyLevel};
use crate::dynamixel::error::ProtocolError;
use crate::dynamixel::packet::BROADCAST_ID;

/// `writes` is `(id, bytes)` per servo; every `bytes` has the same length, for example
/// `[(1, 2048i32.to_le_bytes()), (2, 1024i32.to_le_bytes())]` for Goal Position.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SyncWrite<'a, D> {
    /// The control-table address of the first byte.
    pub address: u16,
    /// `(servo ID, bytes)` per servo, all of one length.
    pub writes: &'a [(u8, D)],
}

impl<D: AsRef<[u8]>> SyncWrite<'_, D> {
    /// Bytes per servo (the first servo's; [`Instruction::validate`] checks the rest).
    pub fn data_len(&self) -> usize {
        self.writes.first().map_or(0, |(_, d)| d.as_ref().len())
    }
}

impl<D: AsRef<[u8]>> Instruction for SyncWrite<'_, D> {
    const CODE: u8 = 0x83;
    const NAME: &'static str = "Sync Write";
    const ANSWERED_AT: ReplyLevel = ReplyLevel::All;
    const RETRY_SAFE: bool = false;
    type Reply = ();

    fn packet_id(&self) -> u8 {
        BROADCAST_ID
    }
    fn address(&self) -> Option<u16> {
        Some(self.address)
    }
    fn validate(&self) -> Result<(), ProtocolError> {
        check_ids(Self::NAME, self.writes.iter().map(|(id, _)| *id))?;
        let len = self.data_len();
        if len == 0 {
            return Err(ProtocolError::Empty { instruction: Self::NAME, what: "data byte per servo" });
        }
        if len > usize::from(u16::MAX) {
            return Err(ProtocolError::TooLarge {
                instruction: Self::NAME,
                what: "data length",
                value: len,
                bits: 16,
            });
        }
        for (id, data) in self.writes {
            if data.as_ref().len() != len {
                return Err(ProtocolError::UnequalLength {
                    instruction: Self::NAME,
                    id: *id,
                    expected: len,
                    actual: data.as_ref().len(),
                });
            }
        }
        Ok(())
    }
    fn encode_params(&self, out: &mut Vec<u8>) {
        out.reserve(4 + self.writes.len() * (1 + self.data_len()));
        out.extend_from_slice(&self.address.to_le_bytes());
        out.extend_from_slice(&(self.data_len() as u16).to_le_bytes());
        for (id, data) in self.writes {
            out.push(*id);
            out.extend_from_slice(data.as_ref());
        }
    }
    fn encode_params_v1(&self, out: &mut Vec<u8>) -> Result<(), ProtocolError> {
        v1_address(Self::NAME, self.address, out)?;
        out.push(u8_field(Self::NAME, "data length", self.data_len())?);
        for (id, data) in self.writes {
            out.push(*id);
            out.extend_from_slice(data.as_ref());
        }
        Ok(())
    }
    fn reply_count(&self) -> usize {
        0
    }
    fn expected_reply(&self, _index: usize, _protocol: Protocol) -> (u8, usize) {
        (BROADCAST_ID, 0)
    }
    fn parse_reply(&self, replies: &Replies, _protocol: Protocol) -> Result<(), ProtocolError> {
        match replies.len() {
            0 => Ok(()),
            n => Err(ProtocolError::ReplyCount { expected: 0, actual: n }),
        }
    }
}
