//! CRC-16 of Protocol 2.0: polynomial 0x8005, initial value 0, no reflection, no final
//! XOR (the catalogue's CRC-16/UMTS; *not* the reflected CRC-16/ARC the manual's name
//! suggests).

const POLY: u16 = 0x8005;

const fn make_table() -> [u16; 256] {
    let mut table = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u16) << 8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x8000 != 0 { (crc << 1) ^ POLY } else { crc << 1 };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
}

static TABLE: [u16; 256] = make_table();

/// Continues a CRC over `data`; start with `crc = 0` for a whole packet.
#[inline]
pub fn update(mut crc: u16, data: &[u8]) -> u16 {
    for &byte in data {
        crc = (crc << 8) ^ TABLE[usize::from(((crc >> 8) as u8) ^ byte)];
    }
    crc
}

/// The CRC of `data` from scratch.
#[inline]
pub fn checksum(data: &[u8]) -> u16 {
    update(0, data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn catalogue_check_value() {
        assert_eq!(checksum(b"123456789"), 0xFEE8);
    }

    #[test]
    fn incremental_equals_whole() {
        let data = b"tendon spools wind string";
        let (a, b) = data.split_at(7);
        assert_eq!(update(update(0, a), b), checksum(data));
    }
}
