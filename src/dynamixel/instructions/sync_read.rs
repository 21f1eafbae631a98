//! Sync Read (0x82): the same `len` bytes from `address` of several servos, one status
//! packet each, in the order of the ID list. A servo missing from the chain silences
//! the ones after it, so the data is a prefix in request order ([`SyncReadData`]).
//! The request is Fast Sync Read's too ([`SyncReadRequest`]); only the reply differs.

use super::fast_reply::FastOutcome;
use super::{
    check_ids, check_read_len, encode_span, expect_status, Instruction, Protocol, Replies, ReplyForm,
    ReplyLevel, Response,
};
use crate::dynamixel::control_table::{Reg, RegValue};
use crate::dynamixel::error::ProtocolError;
use crate::dynamixel::packet::BROADCAST_ID;
use crate::dynamixel::status::ALERT;

/// A Sync Read request: the same `len` bytes at `address` from each of `ids`. One
/// request and one reply layout for both forms: each servo's status packet (`FAST` false,
/// [`SyncRead`]) or one combined packet (`FAST` true, [`super::FastSyncRead`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SyncReadRequest<'a, const FAST: bool> {
    /// The control-table address of the first byte.
    pub address: u16,
    /// The number of bytes per servo.
    pub len: u16,
    /// The servos asked, in answering order.
    pub ids: &'a [u8],
}

/// Sync Read: the same item from several servos, one status packet each.
pub type SyncRead<'a> = SyncReadRequest<'a, false>;

impl<const FAST: bool> SyncReadRequest<'_, FAST> {
    /// Fills `out` (reusing its buffers) from checked replies, one status packet per
    /// servo in request order; on an error `out` holds the servos before it.
    pub fn parse_reply_into(&self, replies: &Replies, out: &mut SyncReadData) -> Result<(), ProtocolError> {
        let ids = self.ids;
        out.reset(self.address, self.len, ids);
        if replies.len() > ids.len() {
            return Err(ProtocolError::ReplyCount { expected: ids.len(), actual: replies.len() });
        }
        for (index, &id) in ids.iter().enumerate().take(replies.len()) {
            let s = expect_status(replies, index, id, usize::from(self.len))?;
            out.set(index, if s.alert { ALERT } else { 0 }, s.data);
        }
        if replies.len() < ids.len() {
            return Err(ProtocolError::ReplyCount { expected: ids.len(), actual: replies.len() });
        }
        Ok(())
    }
}

impl<const FAST: bool> Instruction for SyncReadRequest<'_, FAST> {
    const CODE: u8 = if FAST { 0x8A } else { 0x82 };
    const NAME: &'static str = if FAST { "Fast Sync Read" } else { "Sync Read" };
    const ANSWERED_AT: ReplyLevel = ReplyLevel::Read;
    const RETRY_SAFE: bool = true;
    const FORM: ReplyForm = if FAST { ReplyForm::Combined } else { ReplyForm::Statuses };
    type Reply = SyncReadData;

    fn packet_id(&self) -> u8 {
        BROADCAST_ID
    }
    fn address(&self) -> Option<u16> {
        Some(self.address)
    }
    fn validate(&self) -> Result<(), ProtocolError> {
        check_ids(Self::NAME, self.ids.iter().copied())?;
        check_read_len(Self::NAME, self.len)
    }
    fn encode_params(&self, out: &mut Vec<u8>) {
        encode_span(self.address, self.len, out);
        out.extend_from_slice(self.ids);
    }
    fn reply_count(&self) -> usize {
        self.ids.len()
    }
    fn expected_reply(&self, index: usize, _protocol: Protocol) -> (u8, usize) {
        (self.ids[index], usize::from(self.len))
    }
    fn parse_reply(&self, replies: &Replies, _protocol: Protocol) -> Result<SyncReadData, ProtocolError> {
        let mut out = SyncReadData::new();
        self.parse_reply_into(replies, &mut out)?;
        Ok(out)
    }
}

/// `dst.copy_from_slice(src)` for the few bytes of one servo's block, in 4-byte moves
/// rather than a call to `memcpy`, which costs more than the copy at these sizes.
#[inline]
pub(crate) fn copy_small(dst: &mut [u8], src: &[u8]) {
    let mut d = dst.chunks_exact_mut(4);
    let mut s = src.chunks_exact(4);
    for (a, b) in (&mut d).zip(&mut s) {
        a.copy_from_slice(b);
    }
    for (a, b) in d.into_remainder().iter_mut().zip(s.remainder()) {
        *a = *b;
    }
}

/// The same item read from several servos, laid out contiguously in request order.
/// Reuse one across control cycles: refilling it does not allocate once it has grown.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SyncReadData {
    address: u16,
    len: usize,
    ids: Vec<u8>,
    errors: Vec<u8>,
    data: Vec<u8>,
    received: usize,
}

impl SyncReadData {
    /// An empty buffer, sized by its first read.
    pub fn new() -> Self {
        Self::default()
    }

    /// Empties it for a read of `len` bytes at `address` from `ids`.
    pub fn reset(&mut self, address: u16, len: u16, ids: &[u8]) {
        self.address = address;
        self.len = usize::from(len);
        if self.ids != ids {
            self.ids.clear();
            self.ids.extend_from_slice(ids);
        }
        // Bytes past `received` are never shown, so a same-sized refill need not
        // clear them first (the control loop refills every cycle).
        self.errors.resize(ids.len(), 0);
        self.data.resize(ids.len() * self.len, 0);
        self.received = 0;
    }

    /// Stores the `index`-th servo's block; blocks arrive in order.
    #[inline]
    pub(crate) fn set(&mut self, index: usize, error: u8, data: &[u8]) {
        self.errors[index] = error;
        copy_small(&mut self.data[index * self.len..(index + 1) * self.len], data);
        self.received = index + 1;
    }

    /// Lets `fill` write the data and error bytes directly; it returns how many blocks it filled.
    pub(crate) fn fill_from(
        &mut self,
        fill: impl FnOnce(&mut [u8], &mut [u8]) -> FastOutcome,
    ) -> FastOutcome {
        let outcome = fill(&mut self.data, &mut self.errors);
        self.received = outcome.blocks;
        outcome
    }

    /// The control-table address read.
    pub fn address(&self) -> u16 {
        self.address
    }
    /// Bytes per servo.
    pub fn len(&self) -> usize {
        self.len
    }
    /// Whether no servo's data was received.
    pub fn is_empty(&self) -> bool {
        self.received == 0
    }
    /// The IDs asked, in request order.
    pub fn ids(&self) -> &[u8] {
        &self.ids
    }
    /// How many servos' data is present: always a prefix of [`Self::ids`].
    pub fn received(&self) -> usize {
        self.received
    }
    /// Whether every servo asked answered.
    pub fn is_complete(&self) -> bool {
        self.received == self.ids.len()
    }
    /// The first ID whose data is missing.
    pub fn missing(&self) -> Option<u8> {
        self.ids.get(self.received).copied()
    }
    /// The raw error byte of the `index`-th servo.
    pub fn error_byte(&self, index: usize) -> Option<u8> {
        (index < self.received).then(|| self.errors[index])
    }
    /// The `index`-th servo's alert flag.
    pub fn alert(&self, index: usize) -> bool {
        self.error_byte(index).is_some_and(|e| e & ALERT != 0)
    }
    /// The `index`-th servo's bytes, if received.
    pub fn data(&self, index: usize) -> Option<&[u8]> {
        (index < self.received).then(|| &self.data[index * self.len..(index + 1) * self.len])
    }
    /// The bytes of servo `id`, if received.
    pub fn get(&self, id: u8) -> Option<&[u8]> {
        self.ids.iter().position(|&i| i == id).and_then(|index| self.data(index))
    }
    /// `(id, alert, data)` of every received servo, in request order.
    pub fn iter(&self) -> impl Iterator<Item = (u8, bool, &[u8])> + '_ {
        (0..self.received)
            .map(|i| (self.ids[i], self.errors[i] & ALERT != 0, &self.data[i * self.len..(i + 1) * self.len]))
    }
    /// `reg`'s value in the `index`-th servo's bytes, if received and the read covered
    /// it: `data.value(k, PRESENT_POSITION)` after a read from Present Current on.
    pub fn value<V: RegValue>(&self, index: usize, reg: Reg<V>) -> Option<V> {
        reg.decode_in(self.data(index)?, self.address)
    }
    /// `reg` of every received servo whose read covered it, in request order.
    pub fn values<V: RegValue>(&self, reg: Reg<V>) -> impl Iterator<Item = Response<V>> + '_ {
        (0..self.received).filter_map(move |index| {
            let value = self.value(index, reg)?;
            Some(Response { id: self.ids[index], alert: self.alert(index), value })
        })
    }
    fn bytes<const N: usize>(&self, index: usize, offset: usize) -> Option<[u8; N]> {
        self.data(index)?.get(offset..offset + N)?.try_into().ok()
    }
    /// A little-endian field at `offset` within the `index`-th servo's bytes.
    pub fn u8_at(&self, index: usize, offset: usize) -> Option<u8> {
        self.bytes::<1>(index, offset).map(|b| b[0])
    }
    /// A little-endian `u16` at `offset` within the `index`-th servo's bytes.
    pub fn u16_at(&self, index: usize, offset: usize) -> Option<u16> {
        self.bytes(index, offset).map(u16::from_le_bytes)
    }
    /// A little-endian `i16` at `offset` within the `index`-th servo's bytes.
    pub fn i16_at(&self, index: usize, offset: usize) -> Option<i16> {
        self.bytes(index, offset).map(i16::from_le_bytes)
    }
    /// A little-endian `u32` at `offset` within the `index`-th servo's bytes.
    pub fn u32_at(&self, index: usize, offset: usize) -> Option<u32> {
        self.bytes(index, offset).map(u32::from_le_bytes)
    }
    /// A little-endian `i32` at `offset` within the `index`-th servo's bytes.
    pub fn i32_at(&self, index: usize, offset: usize) -> Option<i32> {
        self.bytes(index, offset).map(i32::from_le_bytes)
    }
}
