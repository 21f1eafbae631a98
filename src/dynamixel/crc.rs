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

/// `TABLES[k][b]`: the CRC of byte `b` followed by `k` zero bytes. `TABLES[0]` is the
/// classic byte-at-a-time table; the others let [`update`] take 8, 4 or 2 bytes per
/// step (slicing), since a 16-bit register is wholly shifted out after two bytes.
static TABLES: [[u16; 256]; 8] = make_tables();

const fn make_tables() -> [[u16; 256]; 8] {
    let mut tables = [[0u16; 256]; 8];
    tables[0] = make_table();
    let mut k = 1;
    while k < 8 {
        let mut b = 0;
        while b < 256 {
            let prev = tables[k - 1][b];
            tables[k][b] = (prev << 8) ^ tables[0][(prev >> 8) as usize];
            b += 1;
        }
        k += 1;
    }
    tables
}

#[inline(always)]
fn t(k: usize, b: u8) -> u16 {
    TABLES[k][usize::from(b)]
}

/// Continues a CRC over `data`; start with `crc = 0` for a whole packet.
#[inline(always)]
pub fn update(mut crc: u16, data: &[u8]) -> u16 {
    let mut chunks = data.chunks_exact(8);
    for c in &mut chunks {
        let [hi, lo] = crc.to_be_bytes();
        crc = t(7, c[0] ^ hi)
            ^ t(6, c[1] ^ lo)
            ^ t(5, c[2])
            ^ t(4, c[3])
            ^ t(3, c[4])
            ^ t(2, c[5])
            ^ t(1, c[6])
            ^ t(0, c[7]);
    }
    let rest = chunks.remainder();
    match rest.len() {
        0 => {}
        1 => crc = (crc << 8) ^ t(0, ((crc >> 8) as u8) ^ rest[0]),
        // 2..=7 bytes in one step: the lookups are independent, so a short block
        // (a fast reply's 6-byte block) costs one table latency, not three.
        r => {
            let [hi, lo] = crc.to_be_bytes();
            let mut acc = t(r - 1, rest[0] ^ hi) ^ t(r - 2, rest[1] ^ lo);
            for (i, &b) in rest.iter().enumerate().skip(2) {
                acc ^= t(r - 1 - i, b);
            }
            crc = acc;
        }
    }
    crc
}

/// Continues a CRC over its own two bytes, little-endian (as a fast reply's running
/// CRC is followed by itself): both bytes XOR to `hi ^ lo`, one step.
#[inline(always)]
pub fn update_over_itself(crc: u16) -> u16 {
    let [hi, lo] = crc.to_be_bytes();
    t(1, hi ^ lo) ^ t(0, lo ^ hi)
}

/// The byte-at-a-time form, kept as the reference the sliced one is tested against.
pub fn update_bytewise(mut crc: u16, data: &[u8]) -> u16 {
    for &byte in data {
        crc = (crc << 8) ^ t(0, ((crc >> 8) as u8) ^ byte);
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
    fn sliced_equals_bytewise_for_every_length_and_start() {
        let data: Vec<u8> = (0..300u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8).collect();
        for start in [0u16, 1, 0x8005, 0xFFFF, 0x1234] {
            for len in 0..data.len() {
                assert_eq!(
                    update(start, &data[..len]),
                    update_bytewise(start, &data[..len]),
                    "start {start:#x} len {len}"
                );
            }
        }
    }

    #[test]
    fn continuing_over_itself_equals_continuing_over_its_bytes() {
        for crc in [0u16, 1, 0x00FF, 0xFF00, 0x8005, 0xBEEF, 0xFFFF] {
            assert_eq!(update_over_itself(crc), update_bytewise(crc, &crc.to_le_bytes()));
        }
    }

    #[test]
    fn incremental_equals_whole() {
        let data = b"tendon spools wind string";
        let (a, b) = data.split_at(7);
        assert_eq!(update(update(0, a), b), checksum(data));
    }
}
