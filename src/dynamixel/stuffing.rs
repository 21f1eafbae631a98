//! Byte stuffing of Protocol 2.0: inside a packet body, every `FF FF FD` of the original
//! data is followed by an extra `FD` on the wire, so the header pattern never appears.
//!
//! The look-behind runs on the *original* (de-stuffed) bytes in both directions; two
//! widely used implementations get this wrong on inputs like `FF FF FD FF FD FD`.

/// Appends `data` to `out`, stuffed.
#[inline]
pub fn stuff_into(data: &[u8], out: &mut Vec<u8>) {
    let mut window = 0u32;
    for &byte in data {
        out.push(byte);
        window = ((window << 8) | u32::from(byte)) & 0x00FF_FFFF;
        if window == 0x00FF_FFFD {
            out.push(0xFD);
            window = 0;
        }
    }
}

/// Appends the de-stuffed form of `wire` to `out`.
#[inline]
pub fn unstuff_into(wire: &[u8], out: &mut Vec<u8>) {
    unstuff_after(&[], wire, out);
}

/// Appends the de-stuffed form of `wire` to `out`, where `wire` continues a body whose
/// first bytes `before` (the instruction byte) are already read: they count for the
/// look-behind but are not appended.
#[inline]
pub fn unstuff_after(before: &[u8], wire: &[u8], out: &mut Vec<u8>) {
    let mut window = before.iter().fold(0u32, |w, &b| ((w << 8) | u32::from(b)) & 0x00FF_FFFF);
    let mut skip_next_fd = false;
    for &byte in wire {
        if skip_next_fd {
            skip_next_fd = false;
            if byte == 0xFD {
                continue;
            }
        }
        out.push(byte);
        window = ((window << 8) | u32::from(byte)) & 0x00FF_FFFF;
        if window == 0x00FF_FFFD {
            skip_next_fd = true;
            window = 0;
        }
    }
}

/// How many bytes `data` takes once stuffed.
pub fn stuffed_len(data: &[u8]) -> usize {
    let mut window = 0u32;
    let mut extra = 0;
    for &byte in data {
        window = ((window << 8) | u32::from(byte)) & 0x00FF_FFFF;
        if window == 0x00FF_FFFD {
            extra += 1;
            window = 0;
        }
    }
    data.len() + extra
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stuffed(data: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        stuff_into(data, &mut out);
        out
    }

    fn unstuffed(data: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        unstuff_into(data, &mut out);
        out
    }

    #[test]
    fn stuffs_the_header_pattern() {
        assert_eq!(
            stuffed(&[0x74, 0x00, 0xFF, 0xFF, 0xFD, 0xFF]),
            [0x74, 0x00, 0xFF, 0xFF, 0xFD, 0xFD, 0xFF]
        );
    }

    #[test]
    fn the_case_other_drivers_lose_a_byte_on() {
        let original = [0x03, 0xFF, 0xFF, 0xFD, 0xFF, 0xFD, 0xFD];
        let wire = stuffed(&original);
        assert_eq!(wire, [0x03, 0xFF, 0xFF, 0xFD, 0xFD, 0xFF, 0xFD, 0xFD]);
        assert_eq!(unstuffed(&wire), original);
        assert_eq!(stuffed_len(&original), wire.len());
    }

    #[test]
    fn round_trips_every_short_sequence_of_the_critical_bytes() {
        let alphabet = [0x00, 0xFD, 0xFF];
        for len in 0..=8u32 {
            for code in 0..3usize.pow(len) {
                let mut c = code;
                let data: Vec<u8> = (0..len)
                    .map(|_| {
                        let b = alphabet[c % 3];
                        c /= 3;
                        b
                    })
                    .collect();
                let wire = stuffed(&data);
                assert_eq!(unstuffed(&wire), data, "{data:02X?}");
                assert!(!wire.windows(4).any(|w| w == [0xFF, 0xFF, 0xFD, 0x00]), "{wire:02X?}");
            }
        }
    }
}
