//! Message bytes without their zero words, and LEB128 integers: a relay frame's 64 slots
//! cost what its few used ones hold.

/// Appends `value` as an unsigned LEB128 varint.
pub fn put_varint(out: &mut Vec<u8>, mut value: u64) {
    while value >= 0x80 {
        out.push((value as u8) | 0x80);
        value >>= 7;
    }
    out.push(value as u8);
}

/// Reads a varint at `*at`, moving past it; `None` when the bytes end first or it overflows.
pub fn take_varint(bytes: &[u8], at: &mut usize) -> Option<u64> {
    let mut value = 0u64;
    for shift in (0..64).step_by(7) {
        let b = *bytes.get(*at)?;
        *at += 1;
        value |= u64::from(b & 0x7f).checked_shl(shift)?;
        if b & 0x80 == 0 {
            return Some(value);
        }
    }
    None
}

/// Bytes a mask byte covers: eight words.
const GROUP: usize = 64;

/// Appends `bytes` squeezed: their length, then for every 64 bytes (the last zero-padded) a
/// mask byte whose bit `j` says word `j` is not zero, and those words. Whole zero words are
/// what a message's unused fields and padding leave, and a mask costs one pass with no
/// branch on the byte level.
pub fn put_squeezed(out: &mut Vec<u8>, bytes: &[u8]) {
    put_varint(out, bytes.len() as u64);
    out.reserve(bytes.len() + bytes.len() / GROUP + 1);
    let mut groups = bytes.chunks_exact(GROUP);
    for group in &mut groups {
        put_group(out, group);
    }
    let rest = groups.remainder();
    if !rest.is_empty() {
        let mut last = [0u8; GROUP];
        last[..rest.len()].copy_from_slice(rest);
        put_group(out, &last);
    }
}

fn put_group(out: &mut Vec<u8>, group: &[u8]) {
    let mask_at = out.len();
    out.push(0);
    let mut mask = 0u8;
    for (j, word) in group.chunks_exact(8).enumerate() {
        let w = [
            word[0], word[1], word[2], word[3], word[4], word[5], word[6], word[7],
        ];
        if u64::from_ne_bytes(w) != 0 {
            mask |= 1 << j;
            out.extend_from_slice(word);
        }
    }
    out[mask_at] = mask;
}

/// Reads bytes written by [`put_squeezed`] at `*at`, moving past them; `None` for bytes it
/// could not have written (cut short, a length beyond any message, padding that is not zero).
pub fn take_squeezed(bytes: &[u8], at: &mut usize) -> Option<Vec<u8>> {
    let len = usize::try_from(take_varint(bytes, at)?).ok()?;
    // a length beyond what is left is garbage, not a message to allocate for
    if len > crate::log::MAX_MESSAGE {
        return None;
    }
    let padded = len.div_ceil(GROUP) * GROUP;
    let mut out = Vec::with_capacity(padded);
    while out.len() < padded {
        let mask = *bytes.get(*at)?;
        *at += 1;
        for j in 0..GROUP / 8 {
            if mask & (1 << j) == 0 {
                out.extend_from_slice(&[0; 8]);
            } else {
                out.extend_from_slice(bytes.get(*at..at.checked_add(8)?)?);
                *at += 8;
            }
        }
    }
    if out[len..].iter().any(|&b| b != 0) {
        return None;
    }
    out.truncate(len);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip(bytes: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        put_squeezed(&mut out, bytes);
        let mut at = 0;
        let back = take_squeezed(&out, &mut at).expect("reads back");
        assert_eq!(at, out.len(), "reads every byte it wrote");
        assert_eq!(back, bytes);
        out
    }

    #[test]
    fn squeezed_bytes_read_back_and_long_zero_runs_cost_little() {
        round_trip(&[]);
        round_trip(&[0]);
        round_trip(&[1, 0, 0, 2, 0, 0, 0, 0, 0, 3, 0]);
        round_trip(&[7; 300]);
        round_trip(&[3; 64]);
        round_trip(&[3; 65]);
        // a relay frame's unused slots: a bit per zero word
        let mut frame = vec![0u8; 4128];
        frame[..40].fill(9);
        frame[100] = 1;
        assert_eq!(round_trip(&frame).len(), 2 + 65 + 6 * 8);
    }

    #[test]
    fn every_byte_pattern_reads_back() {
        // every pattern of 12 words, zero or not, at every length up to two groups
        for bits in 0u32..(1 << 12) {
            let bytes: Vec<u8> = (0..96).map(|i| ((bits >> (i / 8)) & 1) as u8).collect();
            for len in [0, 1, 7, 8, 9, 63, 64, 65, 96] {
                round_trip(&bytes[..len]);
            }
        }
    }

    #[test]
    fn cut_or_inflated_input_is_refused_not_read() {
        let mut out = Vec::new();
        put_squeezed(&mut out, &[5, 6, 7, 0, 0, 0, 0, 0, 8]);
        for cut in 0..out.len() {
            assert!(take_squeezed(&out[..cut], &mut 0).is_none(), "cut at {cut}");
        }
        // a padding byte that is not zero is not what the writer wrote
        let mut padded = Vec::new();
        put_squeezed(&mut padded, &[5]);
        *padded.last_mut().expect("a word") = 1;
        assert!(take_squeezed(&padded, &mut 0).is_none());
        let mut huge = Vec::new();
        put_varint(&mut huge, u64::MAX);
        assert!(take_squeezed(&huge, &mut 0).is_none());
        assert!(take_varint(&[0xff; 11], &mut 0).is_none());
    }
}
