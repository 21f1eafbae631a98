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
/// classic byte-at-a-time table; the others let [`update`] take up to 16 bytes per
/// step (slicing): a 16-bit register is wholly shifted out after two bytes, so each
/// step is independent lookups XORed together, one table latency per 16 bytes.
static TABLES: [[u16; 256]; 16] = make_tables();

const fn make_tables() -> [[u16; 256]; 16] {
    let mut tables = [[0u16; 256]; 16];
    tables[0] = make_table();
    let mut k = 1;
    while k < 16 {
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

/// One step over `N` bytes (2 <= N <= 16): the register XORs into the first two.
/// The same as [`update`] over those bytes.
#[inline(always)]
pub fn step<const N: usize>(crc: u16, mut x: [u8; N]) -> u16 {
    let [hi, lo] = crc.to_be_bytes();
    x[0] ^= hi;
    x[1] ^= lo;
    let mut acc = 0;
    let mut j = 0;
    while j < N {
        acc ^= t(N - 1 - j, x[j]);
        j += 1;
    }
    acc
}

/// Continues a CRC over `data`; start with `crc = 0` for a whole packet.
#[inline(always)]
pub fn update(mut crc: u16, data: &[u8]) -> u16 {
    let mut chunks = data.chunks_exact(16);
    for c in &mut chunks {
        let mut x = [0u8; 16];
        x.copy_from_slice(c);
        crc = step(crc, x);
    }
    let rest = chunks.remainder();
    // The tail as one step of its own fixed size (a jump, then independent lookups):
    // a fast reply's block (6 or 12 bytes) costs one table latency.
    fn fixed<const N: usize>(rest: &[u8]) -> [u8; N] {
        rest.try_into().unwrap_or([0; N])
    }
    match rest.len() {
        1 => crc = (crc << 8) ^ t(0, ((crc >> 8) as u8) ^ rest[0]),
        2 => crc = step::<2>(crc, fixed(rest)),
        3 => crc = step::<3>(crc, fixed(rest)),
        4 => crc = step::<4>(crc, fixed(rest)),
        5 => crc = step::<5>(crc, fixed(rest)),
        6 => crc = step::<6>(crc, fixed(rest)),
        7 => crc = step::<7>(crc, fixed(rest)),
        8 => crc = step::<8>(crc, fixed(rest)),
        9 => crc = step::<9>(crc, fixed(rest)),
        10 => crc = step::<10>(crc, fixed(rest)),
        11 => crc = step::<11>(crc, fixed(rest)),
        12 => crc = step::<12>(crc, fixed(rest)),
        13 => crc = step::<13>(crc, fixed(rest)),
        14 => crc = step::<14>(crc, fixed(rest)),
        15 => crc = step::<15>(crc, fixed(rest)),
        _ => {}
    }
    crc
}

/// The byte-at-a-time form, kept as the reference the sliced one is tested against.
pub fn update_bytewise(mut crc: u16, data: &[u8]) -> u16 {
    for &byte in data {
        crc = (crc << 8) ^ t(0, ((crc >> 8) as u8) ^ byte);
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
