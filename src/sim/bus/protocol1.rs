//! Protocol 1.0 on the in-process bus: what servos set to Protocol Type 1 (address 13)
//! hear and answer. They decode the line with the 1.0 codec and ignore 2.0 packets, as
//! servos on 2.0 ignore 1.0 ones, so one bus can carry both.
//!
//! Instructions run through the same servo code as 2.0 (same control table, same
//! refusals); only the framing and the status byte differ. 1.0's status byte is a bit
//! field, so the X-series' error numbers land on its bits:
//!
//! | X-series refusal (2.0 number) | 1.0 bit |
//! |---|---|
//! | unknown instruction, Action without Reg Write (2) | instruction 0x40 |
//! | bad checksum (3), when answered at all | checksum 0x10 |
//! | Goal Position outside the position limits (6 on address 116) | angle limit 0x02 |
//! | out of range (4), other limits (6), wrong length (5), read-only, locked EEPROM or undefined address (7), result fail (1) | range 0x08 |
//!
//! and a latched Hardware Error Status sets the 1.0 hardware bits it shares them with
//! (input voltage 0x01, overheating 0x04, overload 0x20) in every reply, as 2.0's alert
//! bit does. Motor encoder and electrical shock have no 1.0 bit: a 1.0 host sees them
//! by reading address 70.
//!
//! Who answers and when is as for 2.0: Status Return Level, Return Delay Time, wire
//! time, Secondary ID, faults. 1.0 has no broadcast Ping (it is executed, unanswered)
//! and only its Bulk Read answers a broadcast, each listed servo after the one before.
//! A broadcast Reset is ignored, as 2.0's broadcast Factory Reset of everything is.

use super::{SimBus, Status};
use crate::dynamixel::control_table::regs::{GOAL_POSITION, GOAL_VELOCITY};
use crate::dynamixel::device::protocol1::{self as device1, DeviceRequest1};
use crate::dynamixel::device::{status, DeviceRequest};
use crate::dynamixel::protocol1::{self, Decode1, Status1Error, BROADCAST_ID};
use crate::dynamixel::status::HardwareErrorStatus;
use crate::dynamixel::Protocol::V1;

/// The 1.0 error bits of an X-series error number (alert bit ignored) for an
/// instruction that starts at `address`.
pub(crate) fn error_bits(error: u8, address: Option<u16>) -> u8 {
    match error & !status::ALERT {
        0 => 0,
        status::INSTRUCTION => Status1Error::INSTRUCTION,
        status::CRC => Status1Error::CHECKSUM,
        // Goal PWM, Current and Velocity (100..108) have limits too; a write that starts
        // past them and fails a limit failed Goal Position's.
        status::DATA_LIMIT
            if address.is_some_and(|a| a > GOAL_VELOCITY.address() && a <= GOAL_POSITION.address()) =>
        {
            Status1Error::ANGLE_LIMIT
        }
        _ => Status1Error::RANGE,
    }
}

/// The 1.0 hardware bits of a Hardware Error Status value.
pub(crate) fn hardware_bits(hardware_error_status: u8) -> u8 {
    let mut bits = 0;
    if hardware_error_status & HardwareErrorStatus::INPUT_VOLTAGE != 0 {
        bits |= Status1Error::INPUT_VOLTAGE;
    }
    if hardware_error_status & HardwareErrorStatus::OVERHEATING != 0 {
        bits |= Status1Error::OVERHEATING;
    }
    if hardware_error_status & HardwareErrorStatus::OVERLOAD != 0 {
        bits |= Status1Error::OVERLOAD;
    }
    bits
}

impl Status<'_> {
    /// Encodes the answer into `reply` as a 1.0 status packet.
    pub(super) fn encode1(&self, reply: &mut Vec<u8>) {
        let hardware =
            if self.error & status::ALERT != 0 { hardware_bits(self.hardware_error_status) } else { 0 };
        let address = match self.request {
            Some(
                DeviceRequest::Read { address, .. }
                | DeviceRequest::Write { address, .. }
                | DeviceRequest::RegWrite { address, .. },
            ) => Some(*address),
            _ => None,
        };
        let bits = error_bits(self.error, address) | hardware;
        // A 1.0 Ping answers with no parameters; a refusal carries none either.
        let refused_or_ping =
            bits & Status1Error::FAILURES != 0 || matches!(self.request, Some(DeviceRequest::Ping));
        let data = if refused_or_ping { &[][..] } else { self.data };
        if protocol1::encode_status(self.id, bits, data, reply).is_err() {
            // More than a 1.0 status packet can carry (a Read of over 253 bytes).
            reply.clear();
            let _ = protocol1::encode_status(self.id, Status1Error::RANGE | hardware, &[], reply);
        }
    }
}

impl SimBus {
    /// Whether any servo on this bus's baud listens for 1.0 packets.
    pub(super) fn hears_protocol1(&self) -> bool {
        let baud = self.baud;
        self.servos.iter().any(|s| s.listens(baud, V1))
    }

    /// Decodes and executes every whole 1.0 packet on the line, as
    /// [`SimBus::process_line`] does for 2.0.
    pub(super) fn process_line1(&mut self, old_len: usize, start_ns: u64) {
        let byte_ns = self.byte_ns();
        let end_of = |last_plus_one: usize| start_ns + last_plus_one.saturating_sub(old_len) as u64 * byte_ns;
        let mut params = std::mem::take(&mut self.params);
        let mut pos = 0;
        loop {
            match protocol1::decode(&self.line1[pos..], &mut params) {
                Decode1::Packet(p) => {
                    let end_ns = end_of(pos + p.consumed);
                    pos += p.consumed;
                    self.execute_packet1(p.id, p.code, &params, end_ns);
                }
                Decode1::BadChecksum { consumed, id, .. } => {
                    // `consumed` skips only the header, to hunt inside; the servo has read
                    // the whole packet before it can check the sum.
                    let start = pos + consumed - 2;
                    let end = start + 4 + usize::from(self.line1[start + 3]);
                    if self.answer_crc_errors && id != BROADCAST_ID {
                        self.answer_crc_error(V1, id, end_of(end));
                    }
                    pos += consumed;
                }
                Decode1::Incomplete { garbage } => {
                    pos += garbage;
                    break;
                }
            }
        }
        self.params = params;
        self.line1.drain(..pos);
    }

    fn execute_packet1(&mut self, id: u8, instruction: u8, params: &[u8], end_ns: u64) {
        self.hear_packet(V1, id, instruction, end_ns);
        let request = device1::decode(instruction, params);
        if id == BROADCAST_ID {
            if let Ok(request) = request {
                self.execute_broadcast1(&request, end_ns);
            }
            return;
        }
        let request = match request {
            Ok(DeviceRequest1::Common(request)) => Ok(request),
            // Only a broadcast Bulk Read is answered.
            Ok(DeviceRequest1::BulkRead(_)) => return,
            Err(e) => Err(e),
        };
        self.execute_addressed(V1, id, &request, end_ns);
    }

    fn execute_broadcast1(&mut self, request: &DeviceRequest1<'_>, end_ns: u64) {
        match *request {
            DeviceRequest1::BulkRead(entries) => self.chain_replies(V1, entries.iter(), end_ns),
            DeviceRequest1::Common(DeviceRequest::SyncWrite { address, entries, .. }) => {
                self.sync_write(V1, address, entries)
            }
            // Executed by all, answered by none (a broadcast Ping included).
            DeviceRequest1::Common(ref request) => self.execute_on_all(V1, request),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamixel::control_table::regs::GOAL_CURRENT;

    #[test]
    fn x_series_refusals_land_on_the_1_0_bits() {
        assert_eq!(error_bits(status::INSTRUCTION, None), 0x40);
        assert_eq!(error_bits(status::CRC, None), 0x10);
        assert_eq!(error_bits(status::DATA_RANGE | status::ALERT, Some(64)), 0x08);
        assert_eq!(error_bits(status::ACCESS, Some(0)), 0x08);
        assert_eq!(error_bits(status::DATA_LENGTH, Some(116)), 0x08);
        assert_eq!(error_bits(status::DATA_LIMIT, Some(GOAL_POSITION.address())), 0x02);
        assert_eq!(error_bits(status::DATA_LIMIT, Some(GOAL_CURRENT.address())), 0x08);
        assert_eq!(error_bits(status::ALERT, Some(132)), 0);
    }

    #[test]
    fn hardware_errors_with_a_1_0_bit_keep_it() {
        assert_eq!(hardware_bits(0x01 | 0x04 | 0x20), 0x25);
        assert_eq!(
            hardware_bits(HardwareErrorStatus::MOTOR_ENCODER | HardwareErrorStatus::ELECTRICAL_SHOCK),
            0
        );
    }
}
