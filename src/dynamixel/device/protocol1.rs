//! The device side of Protocol 1.0: an instruction packet's (instruction, parameters),
//! as [`protocol1::decode`](crate::dynamixel::protocol1::decode) delivers them, turned
//! into a request a servo can execute. Addresses and lengths are one byte each.
//!
//! Ping, Read, Write, Reg Write, Action, Reset and Sync Write mean what their 2.0
//! namesakes mean, so they decode to the same [`DeviceRequest`] (Reset is 2.0's
//! Factory Reset of everything: 1.0 has no option byte). Bulk Read lays its entries out
//! differently (`00`, then length, ID, address per servo), which its entries know.
//! Every other code (Reboot, Clear, Sync Read, the fast reads, Bulk Write) is unknown
//! to 1.0 and refused as an unknown instruction.

use super::{
    check_ids, code, exact, sync_write_entries, wrong, BulkReadEntries, DeviceRequest, FactoryResetMode,
    RequestError,
};

/// The highest servo ID Protocol 1.0 can address (0xFE is broadcast).
pub const MAX_ID: u8 = 0xFD;

/// A decoded 1.0 instruction, borrowing the packet's parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DeviceRequest1<'a> {
    /// An instruction that does what its 2.0 counterpart does.
    Common(DeviceRequest<'a>),
    /// Bulk Read: each listed servo answers in turn, in list order.
    BulkRead(BulkReadEntries<'a>),
}

/// Decodes a 1.0 instruction packet's instruction code and parameters.
pub fn decode(instruction: u8, params: &[u8]) -> Result<DeviceRequest1<'_>, RequestError> {
    let n = params.len();
    let exact = |want: usize, what: &'static str| exact(instruction, n, want, what);
    let common = match instruction {
        code::PING => {
            exact(0, "0")?;
            DeviceRequest::Ping
        }
        code::READ => {
            exact(2, "2 (address, length)")?;
            DeviceRequest::Read { address: u16::from(params[0]), length: u16::from(params[1]) }
        }
        code::WRITE | code::REG_WRITE => {
            if n < 2 {
                return Err(wrong(instruction, "at least 2 (address, data)", n));
            }
            let (address, data) = (u16::from(params[0]), &params[1..]);
            if instruction == code::WRITE {
                DeviceRequest::Write { address, data }
            } else {
                DeviceRequest::RegWrite { address, data }
            }
        }
        code::ACTION => {
            exact(0, "0")?;
            DeviceRequest::Action
        }
        code::FACTORY_RESET => {
            exact(0, "0")?;
            DeviceRequest::FactoryReset(FactoryResetMode::All)
        }
        code::SYNC_WRITE => {
            if n < 2 {
                return Err(wrong(instruction, "2 (address, length) + entries", n));
            }
            let (address, length, raw) = (u16::from(params[0]), params[1], &params[2..]);
            let what = "2 + a multiple of (1 + length)";
            let entries = sync_write_entries(instruction, raw, length.into(), what, n, MAX_ID)?;
            DeviceRequest::SyncWrite { address, length: u16::from(length), entries }
        }
        code::BULK_READ => {
            if n < 4 || params[0] != 0 || (n - 1) % 3 != 0 {
                return Err(wrong(instruction, "00 + a multiple of 3 (length, ID, address)", n));
            }
            let entries = BulkReadEntries { raw: &params[1..], v1: true };
            check_ids(instruction, MAX_ID, entries.iter().map(|e| e.id))?;
            return Ok(DeviceRequest1::BulkRead(entries));
        }
        _ => return Err(RequestError::UnknownInstruction { instruction }),
    };
    Ok(DeviceRequest1::Common(common))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamixel::device::BulkReadEntry;

    #[test]
    fn the_manuals_bulk_read_lists_length_id_address() {
        // FF FF FE 09 92 | 00 02 01 1E 02 02 24 | 1D
        let params = [0x00, 0x02, 0x01, 0x1E, 0x02, 0x02, 0x24];
        let Ok(DeviceRequest1::BulkRead(entries)) = decode(0x92, &params) else { panic!() };
        let got: Vec<BulkReadEntry> = entries.iter().collect();
        assert_eq!(
            got,
            [
                BulkReadEntry { id: 1, address: 0x1E, length: 2 },
                BulkReadEntry { id: 2, address: 0x24, length: 2 }
            ]
        );
    }

    #[test]
    fn the_manuals_sync_write_gives_each_servo_its_bytes() {
        let params = [0x1E, 0x04, 0x00, 0x10, 0x00, 0x50, 0x01, 0x01, 0x20, 0x02, 0x60, 0x03];
        let Ok(DeviceRequest1::Common(DeviceRequest::SyncWrite { address, length, entries })) =
            decode(0x83, &params)
        else {
            panic!()
        };
        assert_eq!((address, length), (30, 4));
        assert_eq!(entries.for_id(1), Some(&[0x20, 0x02, 0x60, 0x03][..]));
    }

    #[test]
    fn one_byte_addresses_and_a_reset_without_option() {
        assert_eq!(
            decode(0x02, &[43, 1]),
            Ok(DeviceRequest1::Common(DeviceRequest::Read { address: 43, length: 1 }))
        );
        assert_eq!(
            decode(0x03, &[12, 100, 170]),
            Ok(DeviceRequest1::Common(DeviceRequest::Write { address: 12, data: &[100, 170] }))
        );
        assert_eq!(
            decode(0x06, &[]),
            Ok(DeviceRequest1::Common(DeviceRequest::FactoryReset(FactoryResetMode::All)))
        );
    }

    #[test]
    fn instructions_1_0_lacks_and_bad_lengths_are_refused() {
        for code in [0x08, 0x10, 0x20, 0x82, 0x8A, 0x93, 0x9A, 0x55] {
            assert_eq!(decode(code, &[]), Err(RequestError::UnknownInstruction { instruction: code }));
        }
        assert!(matches!(decode(0x02, &[1, 2, 3, 4]), Err(RequestError::WrongLength { .. })));
        assert!(matches!(decode(0x06, &[0xFF]), Err(RequestError::WrongLength { .. })));
        assert!(matches!(decode(0x92, &[0x01, 2, 1, 30]), Err(RequestError::WrongLength { .. })));
        assert!(matches!(decode(0x83, &[30, 2, 1, 0]), Err(RequestError::WrongLength { .. })));
        assert_eq!(
            decode(0x92, &[0, 2, 1, 30, 2, 1, 36]),
            Err(RequestError::DuplicateId { instruction: 0x92, id: 1 })
        );
    }
}
