//! Sync Write (0x83): the same item, a different value for each servo, in one
//! broadcast packet; no servo answers. Encoding writes straight into the caller's
//! buffer, so a control loop that reuses it does not allocate.

use super::{check_ids, parse_unanswered, u8_field, v1_address, Instruction, Protocol, Replies, ReplyLevel};
use crate::dynamixel::control_table::{Reg, RegValue};
use crate::dynamixel::error::ProtocolError;
use crate::dynamixel::packet::BROADCAST_ID;

/// One servo's value in a Sync Write: raw bytes (`[u8; N]`, `Vec<u8>`, `&[u8]`) or a
/// control-table value type (`i32` for Goal Position: its little-endian bytes at its
/// size), so that typed values go on the wire without a copy into byte arrays first.
pub trait SlotData {
    /// The number of bytes on the wire.
    fn byte_len(&self) -> usize;
    /// Appends the bytes to `out`.
    fn append_to(&self, out: &mut Vec<u8>);
}

impl<V: RegValue> SlotData for V {
    fn byte_len(&self) -> usize {
        usize::from(V::SIZE)
    }
    fn append_to(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_bytes()[..usize::from(V::SIZE)]);
    }
}

/// Raw bytes: every type that derefs to `[u8]` (no blanket `AsRef` impl: it could
/// overlap the value types').
macro_rules! slot_bytes {
    ($([$($generics:tt)*] $t:ty),*) => {$(
        impl<$($generics)*> SlotData for $t {
            fn byte_len(&self) -> usize {
                self.len()
            }
            fn append_to(&self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self[..]);
            }
        }
    )*};
}

slot_bytes!([const N: usize] [u8; N], [const N: usize] &[u8; N], [] Vec<u8>, [] &[u8]);

/// `writes` is `(id, value)` per servo, every value of one length: bytes, for example
/// `[(1, 2048i32.to_le_bytes()), (2, 1024i32.to_le_bytes())]` for Goal Position, or the
/// item's value type, `[(1, 2048i32), (2, 1024)]` (see [`SyncWrite::of`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SyncWrite<'a, D> {
    /// The control-table address of the first byte.
    pub address: u16,
    /// `(servo ID, value)` per servo, all of one length.
    pub writes: &'a [(u8, D)],
}

impl<'a, V: RegValue> SyncWrite<'a, V> {
    /// `reg` written to each servo of `writes` as its value type: the size comes from
    /// the item, so no servo's value can have another length.
    pub fn of(reg: Reg<V>, writes: &'a [(u8, V)]) -> Self {
        SyncWrite { address: reg.address(), writes }
    }
}

impl<D: SlotData> SyncWrite<'_, D> {
    /// Bytes per servo (the first servo's; [`Instruction::validate`] checks the rest).
    pub fn data_len(&self) -> usize {
        self.writes.first().map_or(0, |(_, d)| d.byte_len())
    }
}

impl<D: SlotData> Instruction for SyncWrite<'_, D> {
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
            if data.byte_len() != len {
                return Err(ProtocolError::UnequalLength {
                    instruction: Self::NAME,
                    id: *id,
                    expected: len,
                    actual: data.byte_len(),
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
            data.append_to(out);
        }
    }
    fn encode_params_v1(&self, out: &mut Vec<u8>) -> Result<(), ProtocolError> {
        v1_address(Self::NAME, self.address, out)?;
        out.push(u8_field(Self::NAME, "data length", self.data_len())?);
        for (id, data) in self.writes {
            out.push(*id);
            data.append_to(out);
        }
        Ok(())
    }
    fn parse_reply(&self, replies: &Replies, _protocol: Protocol) -> Result<(), ProtocolError> {
        parse_unanswered(replies)
    }
}
