//! Read (0x02): `len` bytes of one servo's control table from `address`.

use super::{
    check_id, check_read_len, encode_span, expect_status, u8_field, v1_address, Instruction, Protocol,
    Replies, ReplyLevel, Response,
};
use crate::dynamixel::error::ProtocolError;

/// Read: bytes of one servo's control table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Read {
    /// The servo ID.
    pub id: u8,
    /// The control-table address of the first byte.
    pub address: u16,
    /// The number of bytes.
    pub len: u16,
}

impl Instruction for Read {
    const CODE: u8 = 0x02;
    const NAME: &'static str = "Read";
    const ANSWERED_AT: ReplyLevel = ReplyLevel::Read;
    const RETRY_SAFE: bool = true;
    type Reply = Response<Vec<u8>>;

    fn packet_id(&self) -> u8 {
        self.id
    }
    fn address(&self) -> Option<u16> {
        Some(self.address)
    }
    fn validate(&self) -> Result<(), ProtocolError> {
        check_id(self.id)?;
        check_read_len(Self::NAME, self.len)
    }
    fn encode_params(&self, out: &mut Vec<u8>) {
        encode_span(self.address, self.len, out);
    }
    fn encode_params_v1(&self, out: &mut Vec<u8>) -> Result<(), ProtocolError> {
        v1_address(Self::NAME, self.address, out)?;
        out.push(u8_field(Self::NAME, "length", usize::from(self.len))?);
        Ok(())
    }
    fn reply_count(&self) -> usize {
        1
    }
    fn expected_reply(&self, _index: usize, _protocol: Protocol) -> (u8, usize) {
        (self.id, usize::from(self.len))
    }
    fn parse_reply(&self, replies: &Replies, _protocol: Protocol) -> Result<Self::Reply, ProtocolError> {
        let s = expect_status(replies, 0, self.id, usize::from(self.len))?;
        Ok(Response { id: s.id, alert: s.alert, value: s.data.to_vec() })
    }
}
