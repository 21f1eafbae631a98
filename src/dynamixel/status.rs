//! What a status packet's error byte and the Hardware Error Status register say.
//!
//! Protocol 2.0 splits the error byte in two: bits 6..0 are the result of *this*
//! instruction (a failure), bit 7 is the alert, which only says that a hardware error
//! is latched and the instruction still ran. The alert is therefore surfaced as a flag,
//! never as a failure; its cause is read from Hardware Error Status (address 70).

use std::fmt;

/// The alert bit of a Protocol 2.0 error byte.
pub const ALERT: u8 = 0x80;

/// The Protocol 2.0 error numbers (bits 6..0 of a status packet's error byte), as a
/// servo sends them and [`StatusError`] reads them.
pub mod number {
    /// The instruction failed.
    pub const RESULT_FAIL: u8 = 0x01;
    /// Undefined instruction, or Action without a Reg Write before it.
    pub const INSTRUCTION: u8 = 0x02;
    /// The packet's CRC does not match.
    pub const CRC: u8 = 0x03;
    /// Data out of the item's range.
    pub const DATA_RANGE: u8 = 0x04;
    /// Data shorter than the item.
    pub const DATA_LENGTH: u8 = 0x05;
    /// Data outside the item's limit (e.g. Max Position Limit).
    pub const DATA_LIMIT: u8 = 0x06;
    /// Access refused: a read-only item written, a write-only item read, or an EEPROM item written with torque on.
    pub const ACCESS: u8 = 0x07;
    /// Bit 7: a hardware error is latched (read Hardware Error Status).
    pub use super::ALERT;
}

/// Why a servo refused an instruction (Protocol 2.0 error number, bits 6..0).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, thiserror::Error)]
pub enum StatusError {
    /// 0x01: the instruction could not be processed (e.g. Clear while moving).
    #[error("result fail (0x01): the instruction could not be processed")]
    ResultFail,
    /// 0x02: undefined instruction, or Action without a registered write.
    #[error("instruction error (0x02): undefined instruction or Action without Reg Write")]
    Instruction,
    /// 0x03: the servo computed a different CRC for the instruction packet.
    #[error("CRC error (0x03): the servo received a corrupt instruction packet")]
    Crc,
    /// 0x04: the value is outside the item's range.
    #[error("data range error (0x04): value outside the item's range")]
    DataRange,
    /// 0x05: fewer bytes than the item's size.
    #[error("data length error (0x05): the write does not cover the whole item")]
    DataLength,
    /// 0x06: the value is outside a configured limit register.
    #[error("data limit error (0x06): value outside the configured limit")]
    DataLimit,
    /// 0x07: read-only, undefined or write-only address, or an EEPROM write with torque on.
    #[error("access error (0x07): read-only or undefined address, or EEPROM write with torque on")]
    Access,
    /// An error number the protocol does not define.
    #[error("undefined error number {0:#04x}")]
    Other(u8),
}

impl StatusError {
    /// The failure in an error byte, if any; the alert bit is ignored.
    pub fn from_byte(error: u8) -> Option<StatusError> {
        Some(match error & !ALERT {
            0x00 => return None,
            number::RESULT_FAIL => StatusError::ResultFail,
            number::INSTRUCTION => StatusError::Instruction,
            number::CRC => StatusError::Crc,
            number::DATA_RANGE => StatusError::DataRange,
            number::DATA_LENGTH => StatusError::DataLength,
            number::DATA_LIMIT => StatusError::DataLimit,
            number::ACCESS => StatusError::Access,
            other => StatusError::Other(other),
        })
    }

    /// The error number on the wire.
    pub fn number(self) -> u8 {
        match self {
            StatusError::ResultFail => number::RESULT_FAIL,
            StatusError::Instruction => number::INSTRUCTION,
            StatusError::Crc => number::CRC,
            StatusError::DataRange => number::DATA_RANGE,
            StatusError::DataLength => number::DATA_LENGTH,
            StatusError::DataLimit => number::DATA_LIMIT,
            StatusError::Access => number::ACCESS,
            StatusError::Other(n) => n,
        }
    }
}

/// A Protocol 2.0 status error byte, decoded.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct StatusByte(pub u8);

impl StatusByte {
    /// A hardware error is latched: read Hardware Error Status. Not a failure.
    pub fn alert(self) -> bool {
        self.0 & ALERT != 0
    }

    /// The failure of this instruction, if it failed.
    pub fn error(self) -> Option<StatusError> {
        StatusError::from_byte(self.0)
    }
}

/// The Hardware Error Status register (address 70); the Shutdown register (63) uses
/// the same bits to choose which of these conditions drop torque.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct HardwareErrorStatus(pub u8);

/// Declares the bits of an error byte, each once: its constant, its name (in
/// [`HardwareErrorStatus::BITS`] and the like, for display) and its test. The 2.0 Hardware
/// Error Status and the 1.0 status error byte are both written with it.
macro_rules! error_bits {
    ($ty:ident { $($(#[$doc:meta])* $konst:ident = $bit:literal, $test:ident, $name:literal;)* }) => {
        impl $ty {
            $($(#[$doc])* pub const $konst: u8 = $bit;)*
            /// Each defined bit with its name, in bit order.
            pub const BITS: &'static [(u8, &'static str)] = &[$((Self::$konst, $name)),*];
            $(
                #[doc = concat!("Whether the ", $name, " bit is set.")]
                pub fn $test(self) -> bool {
                    self.0 & Self::$konst != 0
                }
            )*
            /// Names of the set bits that have one, in bit order.
            pub fn names(self) -> impl Iterator<Item = &'static str> {
                Self::BITS.iter().filter(move |(bit, _)| self.0 & bit != 0).map(|(_, name)| *name)
            }
        }
    };
}
pub(crate) use error_bits;

error_bits! {
    HardwareErrorStatus {
        /// The supply voltage is outside the limits.
        INPUT_VOLTAGE = 0x01, input_voltage, "input voltage error";
        /// The internal temperature is above its limit.
        OVERHEATING = 0x04, overheating, "overheating error";
        /// The motor encoder fails.
        MOTOR_ENCODER = 0x08, motor_encoder, "motor encoder error";
        /// An electrical shock on the circuit, or not enough power to drive the motor.
        ELECTRICAL_SHOCK = 0x10, electrical_shock, "electrical shock error";
        /// A load above the maximum output, lasting.
        OVERLOAD = 0x20, overload, "overload error";
    }
}

impl HardwareErrorStatus {
    /// No condition is latched.
    pub fn is_clear(self) -> bool {
        self.0 == 0
    }
    /// The bits no reboot or cooling cures (all but overload and overheating).
    pub fn fatal(self) -> HardwareErrorStatus {
        HardwareErrorStatus(self.0 & !(Self::OVERLOAD | Self::OVERHEATING))
    }
}

impl fmt::Display for HardwareErrorStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_clear() {
            return f.write_str("no hardware error");
        }
        let mut first = true;
        for name in self.names() {
            if !first {
                f.write_str(", ")?;
            }
            f.write_str(name)?;
            first = false;
        }
        let undefined = self.0 & !Self::BITS.iter().fold(0, |acc, (bit, _)| acc | bit);
        if undefined != 0 {
            if !first {
                f.write_str(", ")?;
            }
            write!(f, "undefined bits {undefined:#04x}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_alert_bit_is_not_a_failure() {
        let byte = StatusByte(0x80);
        assert!(byte.alert());
        assert_eq!(byte.error(), None);
        assert_eq!(StatusByte(0x87).error(), Some(StatusError::Access));
        assert!(StatusByte(0x87).alert());
    }

    #[test]
    fn every_error_number_round_trips() {
        for n in 1..=0x7F {
            let e = StatusError::from_byte(n).unwrap();
            assert_eq!(e.number(), n);
        }
        assert_eq!(StatusError::from_byte(0x04), Some(StatusError::DataRange));
        assert_eq!(StatusError::from_byte(0x08), Some(StatusError::Other(8)));
    }

    #[test]
    fn hardware_error_names_each_bit() {
        assert_eq!(HardwareErrorStatus(0).to_string(), "no hardware error");
        assert_eq!(HardwareErrorStatus(0x24).to_string(), "overheating error, overload error");
        assert_eq!(
            HardwareErrorStatus(0x3D).to_string(),
            "input voltage error, overheating error, motor encoder error, electrical shock error, overload error"
        );
        assert_eq!(HardwareErrorStatus(0x42).to_string(), "undefined bits 0x42");
        let h = HardwareErrorStatus(0x20);
        assert!(h.overload() && !h.overheating() && !h.input_voltage());
    }
}
