//! The bytes of a journal or snapshot: a header, then records framed as a little-endian `u32`
//! length, the payload, and the CRC32 of the payload. A reader that meets a damaged record
//! looks for the next good one instead of giving up on the rest.

use std::ops::Range;

use formation::RobotId;

/// The first bytes of a journal.
pub const JOURNAL_MAGIC: &[u8; 8] = b"CIRBAJNL";
/// The first bytes of a snapshot.
pub const SNAPSHOT_MAGIC: &[u8; 8] = b"CIRBASNP";
/// The format this code writes journals in: a 24-byte header that ends with the sequence
/// floor.
pub const JOURNAL_FORMAT: u16 = 2;
/// The format of snapshots, and of journals written before the sequence floor.
pub const SNAPSHOT_FORMAT: u16 = 1;
/// The encoding of what is learned (postcard of `Learned`), in every header. It is not the
/// wire protocol: the messages between processes may change without touching what robots
/// have kept.
pub const STATE_ENCODING: u16 = 1;
/// Bytes of a snapshot's header, and of a journal's of format 1.
pub const SHORT_HEADER: usize = 16;
/// Bytes of a journal's header of format 2.
pub const JOURNAL_HEADER: usize = 24;
/// Bytes of a record's frame around its payload: its length and its checksum.
pub const FRAME_OVERHEAD: usize = 8;

/// A header as read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// Its format.
    pub format: u16,
    /// The encoding of its records.
    pub encoding: u16,
    /// The robot whose file it is.
    pub robot: u16,
    /// Bytes it takes.
    pub len: usize,
    /// Every sequence number up to this one was used before the file was written (format 2).
    pub seq_floor: u64,
}

/// What is wrong with a header.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HeaderError {
    /// The file does not start with the magic.
    NotOurs,
    /// A format or encoding this code does not read.
    Version {
        /// Its format.
        format: u16,
        /// Its encoding.
        encoding: u16,
    },
}

/// The header of a journal of robot `robot` whose earlier records went up to `seq_floor`.
pub fn journal_header(robot: RobotId, seq_floor: u64) -> [u8; JOURNAL_HEADER] {
    let mut h = [0u8; JOURNAL_HEADER];
    h[..8].copy_from_slice(JOURNAL_MAGIC);
    h[8..10].copy_from_slice(&JOURNAL_FORMAT.to_le_bytes());
    h[10..12].copy_from_slice(&STATE_ENCODING.to_le_bytes());
    h[12..14].copy_from_slice(&robot.get().to_le_bytes());
    h[16..24].copy_from_slice(&seq_floor.to_le_bytes());
    h
}

/// The header of a snapshot of robot `robot`.
pub fn snapshot_header(robot: RobotId) -> [u8; SHORT_HEADER] {
    let mut h = [0u8; SHORT_HEADER];
    h[..8].copy_from_slice(SNAPSHOT_MAGIC);
    h[8..10].copy_from_slice(&SNAPSHOT_FORMAT.to_le_bytes());
    h[10..12].copy_from_slice(&STATE_ENCODING.to_le_bytes());
    h[12..14].copy_from_slice(&robot.get().to_le_bytes());
    h
}

/// Reads the header of `bytes`, which should start with `magic`.
pub fn read_header(bytes: &[u8], magic: &[u8; 8]) -> Result<Header, HeaderError> {
    if bytes.len() < SHORT_HEADER || &bytes[..8] != magic {
        return Err(HeaderError::NotOurs);
    }
    let u16_at = |i: usize| u16::from_le_bytes([bytes[i], bytes[i + 1]]);
    let (format, encoding, robot) = (u16_at(8), u16_at(10), u16_at(12));
    let version = HeaderError::Version { format, encoding };
    if encoding != STATE_ENCODING {
        return Err(version);
    }
    match format {
        SNAPSHOT_FORMAT => Ok(Header {
            format,
            encoding,
            robot,
            len: SHORT_HEADER,
            seq_floor: 0,
        }),
        JOURNAL_FORMAT if magic == JOURNAL_MAGIC && bytes.len() >= JOURNAL_HEADER => {
            let mut floor = [0u8; 8];
            floor.copy_from_slice(&bytes[16..24]);
            Ok(Header {
                format,
                encoding,
                robot,
                len: JOURNAL_HEADER,
                seq_floor: u64::from_le_bytes(floor),
            })
        }
        _ => Err(version),
    }
}

/// Appends `payload`, framed, to `out`.
pub fn frame(payload: &[u8], out: &mut Vec<u8>) {
    out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    out.extend_from_slice(payload);
    out.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
}

/// A record found intact: where its frame lies and where its payload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Found {
    /// The whole frame, within the scanned bytes.
    pub frame: Range<usize>,
    /// Its payload, within the scanned bytes.
    pub payload: Range<usize>,
}

/// Bytes that hold no intact record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Region {
    /// Where, within the scanned bytes.
    pub bytes: Range<usize>,
    /// What was wrong where it starts.
    pub reason: String,
}

/// What a scan found.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Scan {
    /// The intact records, in order.
    pub records: Vec<Found>,
    /// The damaged stretches between and after them, in order.
    pub damaged: Vec<Region>,
}

/// The record framed at `at`, if it is whole, no longer than `max_payload` and its checksum
/// holds; else why not.
fn frame_at(bytes: &[u8], at: usize, max_payload: usize) -> Result<Found, String> {
    let Some(len) = bytes.get(at..at + 4) else {
        return Err("a torn record length".to_string());
    };
    let len = u32::from_le_bytes([len[0], len[1], len[2], len[3]]) as usize;
    if len > max_payload {
        return Err(format!("an implausible record length {len}"));
    }
    let body = at + 4;
    let end = body + len;
    let (Some(payload), Some(crc)) = (bytes.get(body..end), bytes.get(end..end + 4)) else {
        return Err("a torn record".to_string());
    };
    if crc32fast::hash(payload).to_le_bytes() != crc {
        return Err("a record whose checksum does not match".to_string());
    }
    Ok(Found {
        frame: at..end + 4,
        payload: body..end,
    })
}

/// Splits `bytes` into framed records no longer than `max_payload`, taking only those whose
/// payload `accept` takes. After a damaged stretch it looks for the next intact record at
/// every byte, so that damage in the middle costs the records it touches, not those after it.
pub fn scan(bytes: &[u8], max_payload: usize, mut accept: impl FnMut(&[u8]) -> bool) -> Scan {
    let mut scan = Scan::default();
    let mut at = 0;
    while at < bytes.len() {
        let why = match frame_at(bytes, at, max_payload) {
            Ok(found) if accept(&bytes[found.payload.clone()]) => {
                at = found.frame.end;
                scan.records.push(found);
                continue;
            }
            Ok(_) => "a record that does not decode".to_string(),
            Err(why) => why,
        };
        let next = (at + 1..bytes.len())
            .find(|&i| frame_at(bytes, i, max_payload).is_ok_and(|f| accept(&bytes[f.payload])));
        let end = next.unwrap_or(bytes.len());
        scan.damaged.push(Region {
            bytes: at..end,
            reason: why,
        });
        at = end;
    }
    scan
}

#[cfg(test)]
mod tests {
    use super::*;

    fn framed(payloads: &[&[u8]]) -> Vec<u8> {
        let mut out = Vec::new();
        for p in payloads {
            frame(p, &mut out);
        }
        out
    }

    fn payloads(bytes: &[u8], scan: &Scan) -> Vec<Vec<u8>> {
        scan.records
            .iter()
            .map(|f| bytes[f.payload.clone()].to_vec())
            .collect()
    }

    #[test]
    fn intact_records_come_back_in_order() {
        let bytes = framed(&[b"one", b"two", b""]);
        let s = scan(&bytes, 64, |_| true);
        assert_eq!(
            payloads(&bytes, &s),
            vec![b"one".to_vec(), b"two".to_vec(), vec![]]
        );
        assert!(s.damaged.is_empty());
    }

    #[test]
    fn a_flipped_byte_in_the_middle_costs_that_record_alone() {
        let mut bytes = framed(&[b"aaaa", b"bbbb", b"cccc", b"dddd"]);
        bytes[12 + 5] ^= 0x10; // inside "bbbb"
        let s = scan(&bytes, 64, |_| true);
        assert_eq!(
            payloads(&bytes, &s),
            vec![b"aaaa".to_vec(), b"cccc".to_vec(), b"dddd".to_vec()]
        );
        assert_eq!(s.damaged.len(), 1);
        assert_eq!(s.damaged[0].bytes, 12..24);
        assert!(s.damaged[0].reason.contains("checksum"), "{:?}", s.damaged);
    }

    #[test]
    fn a_huge_length_in_the_first_record_costs_that_record_alone() {
        let mut bytes = framed(&[b"aaaa", b"bbbb", b"cccc"]);
        bytes[..4].copy_from_slice(&u32::MAX.to_le_bytes());
        let s = scan(&bytes, 64, |_| true);
        assert_eq!(
            payloads(&bytes, &s),
            vec![b"bbbb".to_vec(), b"cccc".to_vec()]
        );
        assert!(s.damaged[0].reason.contains("implausible"));
    }

    #[test]
    fn a_torn_tail_is_one_region_to_the_end() {
        let mut bytes = framed(&[b"aaaa", b"bbbb"]);
        bytes.truncate(bytes.len() - 3);
        let s = scan(&bytes, 64, |_| true);
        assert_eq!(payloads(&bytes, &s), vec![b"aaaa".to_vec()]);
        assert_eq!(s.damaged[0].bytes, 12..bytes.len());
    }

    #[test]
    fn a_record_the_reader_refuses_is_damage_too() {
        let bytes = framed(&[b"good", b"evil", b"good"]);
        let s = scan(&bytes, 64, |p| p == b"good");
        assert_eq!(s.records.len(), 2);
        assert!(s.damaged[0].reason.contains("decode"));
    }

    #[test]
    fn headers_round_trip_and_strangers_are_refused() {
        let h = journal_header(RobotId::new(3).unwrap(), 77);
        let read = read_header(&h, JOURNAL_MAGIC).unwrap();
        assert_eq!(
            (read.format, read.robot, read.len, read.seq_floor),
            (2, 3, 24, 77)
        );
        let s = snapshot_header(RobotId::new(3).unwrap());
        assert_eq!(read_header(&s, SNAPSHOT_MAGIC).unwrap().len, 16);
        assert_eq!(read_header(&s, JOURNAL_MAGIC), Err(HeaderError::NotOurs));
        let mut old = s;
        old[..8].copy_from_slice(JOURNAL_MAGIC);
        assert_eq!(
            read_header(&old, JOURNAL_MAGIC).unwrap().format,
            1,
            "format 1 journals are read"
        );
        let mut odd = h;
        odd[10] = 9;
        assert!(matches!(
            read_header(&odd, JOURNAL_MAGIC),
            Err(HeaderError::Version { encoding: 9, .. })
        ));
    }
}
