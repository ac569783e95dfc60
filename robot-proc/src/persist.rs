//! Nothing learned is lost: every change of conceptual memory is appended to a journal before
//! the robot acts on it, and now and then the memory is compacted into a snapshot.
//!
//! Files, in `<state>/robot-<id>/`:
//! - `journal.bin`: a 16-byte header (`CIRBAJNL`, format, protocol, robot id), then records, each
//!   a little-endian `u32` length, the postcard-encoded entry, and the CRC32 of those bytes;
//! - `snapshot.bin`: the same header (`CIRBASNP`) and one such record holding the whole memory
//!   and the last journal sequence number it includes. It is written to a temporary file,
//!   fsynced and renamed, so it is either the old snapshot or the new one, never half of each.
//!
//! On start the snapshot is loaded and the journal's later records are replayed. A torn or
//! corrupt record at the journal's end (the robot was killed mid-write) is reported and cut off,
//! never taken; everything before it is kept. A corrupt snapshot is an error naming the file:
//! the robot does not silently start over.
//!
//! A journal append is one `write` before the robot acts: it survives the process being killed
//! at any point. Snapshots are fsynced; journal appends are not, so a power cut may lose the last
//! records the kernel had not yet written.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use ipc_types::PROTOCOL_VERSION;
use serde::{Deserialize, Serialize};

use crate::memory::{ConceptualMemory, Learned};

/// The first bytes of a journal.
pub const JOURNAL_MAGIC: &[u8; 8] = b"CIRBAJNL";
/// The first bytes of a snapshot.
pub const SNAPSHOT_MAGIC: &[u8; 8] = b"CIRBASNP";
/// Version of the journal and snapshot formats.
pub const FORMAT_VERSION: u16 = 1;
const HEADER_LEN: u64 = 16;
/// Largest record a reader accepts: a guard against taking garbage for a length.
const MAX_RECORD: u32 = 16 << 20;

/// Why a robot's memory could not be kept or restored.
#[derive(Debug, thiserror::Error)]
pub enum PersistError {
    /// The state directory cannot be created or used.
    #[error("cannot use the state directory {path}: {source}")]
    Dir {
        /// The directory.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// A file cannot be read or written.
    #[error("cannot {action} {path}: {source}")]
    Io {
        /// What was being done.
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The file is not a journal or snapshot of this runtime.
    #[error("{path} is not a CIRBA {kind} (it does not start with {magic:?})")]
    NotOurs {
        /// The file.
        path: PathBuf,
        /// `journal` or `snapshot`.
        kind: &'static str,
        /// The bytes it should start with.
        magic: &'static str,
    },
    /// The file belongs to another robot.
    #[error("{path} belongs to robot {found}, not to robot {expected}")]
    WrongRobot {
        /// The file.
        path: PathBuf,
        /// Whose it is.
        found: u16,
        /// Who asked.
        expected: u16,
    },
    /// The file was written by another version.
    #[error(
        "{path} is of format {format}, protocol {protocol}; this robot reads format {FORMAT_VERSION}, protocol {PROTOCOL_VERSION}"
    )]
    WrongVersion {
        /// The file.
        path: PathBuf,
        /// Its format.
        format: u16,
        /// Its protocol.
        protocol: u16,
    },
    /// The snapshot is damaged: restoring from it would lose what it held.
    #[error("the snapshot {path} is corrupt ({reason}); it is left as it is for inspection")]
    CorruptSnapshot {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// One journal record.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JournalEntry {
    /// Increases by one with every record; a snapshot includes every record up to its own.
    pub seq: u64,
    /// The change.
    pub change: Learned,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SnapshotBody {
    seq: u64,
    memory: ConceptualMemory,
}

/// A damaged end of a journal that was cut off.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TailDamage {
    /// Where the good records end, bytes from the start.
    pub offset: u64,
    /// Bytes dropped after it.
    pub dropped_bytes: u64,
    /// What was wrong.
    pub reason: String,
}

/// What a journal holds, read without changing it.
#[derive(Debug, Clone, PartialEq)]
pub struct JournalContents {
    /// Every good record, in order.
    pub entries: Vec<JournalEntry>,
    /// The damaged end, if there was one.
    pub damage: Option<TailDamage>,
}

/// What was restored on start.
#[derive(Debug, Clone, PartialEq)]
pub struct Restored {
    /// The memory.
    pub memory: ConceptualMemory,
    /// The last record it includes.
    pub seq: u64,
    /// The last record the snapshot held.
    pub snapshot_seq: u64,
    /// Journal records replayed on top of the snapshot.
    pub replayed: usize,
    /// The damaged end of the journal that was cut off, if any.
    pub damage: Option<TailDamage>,
    /// Whether the robot had kept anything here before (it ran in this state before).
    pub existed: bool,
}

/// The FNV-1a hash of a memory's encoding: two memories with the same digest hold the same.
pub fn memory_digest(memory: &ConceptualMemory) -> u64 {
    let bytes = postcard::to_allocvec(memory).unwrap_or_default();
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn header(magic: &[u8; 8], robot: u16) -> [u8; HEADER_LEN as usize] {
    let mut h = [0u8; HEADER_LEN as usize];
    h[..8].copy_from_slice(magic);
    h[8..10].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
    h[10..12].copy_from_slice(&PROTOCOL_VERSION.to_le_bytes());
    h[12..14].copy_from_slice(&robot.to_le_bytes());
    h
}

fn check_header(
    path: &Path,
    bytes: &[u8],
    magic: &'static [u8; 8],
    kind: &'static str,
    robot: Option<u16>,
) -> Result<u16, PersistError> {
    let not_ours = || PersistError::NotOurs {
        path: path.to_path_buf(),
        kind,
        magic: std::str::from_utf8(magic).unwrap_or("?"),
    };
    if bytes.len() < HEADER_LEN as usize || &bytes[..8] != magic {
        return Err(not_ours());
    }
    let u16_at = |i: usize| u16::from_le_bytes([bytes[i], bytes[i + 1]]);
    let (format, protocol, found) = (u16_at(8), u16_at(10), u16_at(12));
    if format != FORMAT_VERSION || protocol != PROTOCOL_VERSION {
        return Err(PersistError::WrongVersion {
            path: path.to_path_buf(),
            format,
            protocol,
        });
    }
    match robot {
        Some(expected) if expected != found => Err(PersistError::WrongRobot {
            path: path.to_path_buf(),
            found,
            expected,
        }),
        _ => Ok(found),
    }
}

fn frame(payload: &[u8], out: &mut Vec<u8>) {
    out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    out.extend_from_slice(payload);
    out.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
}

/// Splits `bytes` (after the header) into framed payloads; stops at the first damaged record.
fn unframe(bytes: &[u8]) -> (Vec<&[u8]>, Option<(usize, String)>) {
    let mut out = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let damaged = |why: String| Some((at, why));
        let Some(len) = bytes.get(at..at + 4) else {
            return (out, damaged("a torn record length".to_string()));
        };
        let len = u32::from_le_bytes([len[0], len[1], len[2], len[3]]);
        if len > MAX_RECORD {
            return (out, damaged(format!("an implausible record length {len}")));
        }
        let body = at + 4;
        let end = body + len as usize;
        let (Some(payload), Some(crc)) = (bytes.get(body..end), bytes.get(end..end + 4)) else {
            return (out, damaged("a torn record".to_string()));
        };
        if crc32fast::hash(payload).to_le_bytes() != crc {
            return (
                out,
                damaged("a record whose checksum does not match".to_string()),
            );
        }
        out.push(payload);
        at = end + 4;
    }
    (out, None)
}

/// Reads the journal at `path` without changing it (for inspection and for benchmarks).
pub fn read_journal(path: &Path, robot: Option<u16>) -> Result<JournalContents, PersistError> {
    let bytes = std::fs::read(path).map_err(|source| PersistError::Io {
        action: "read",
        path: path.to_path_buf(),
        source,
    })?;
    check_header(path, &bytes, JOURNAL_MAGIC, "journal", robot)?;
    let body = &bytes[HEADER_LEN as usize..];
    let (payloads, damage) = unframe(body);
    let mut entries = Vec::with_capacity(payloads.len());
    let mut good_end = 0usize;
    let mut damage = damage;
    for p in payloads {
        match postcard::from_bytes::<JournalEntry>(p) {
            Ok(e) => {
                entries.push(e);
                good_end += 8 + p.len();
            }
            Err(e) => {
                damage = Some((good_end, format!("a record that does not decode ({e})")));
                break;
            }
        }
    }
    let damage = damage.map(|(offset, reason)| TailDamage {
        offset: HEADER_LEN + offset as u64,
        dropped_bytes: (body.len() - offset) as u64,
        reason,
    });
    Ok(JournalContents { entries, damage })
}

/// Makes an I/O failure of `action` on `path` a [`PersistError::Io`].
fn io(action: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> PersistError {
    let path = path.to_path_buf();
    move |source| PersistError::Io {
        action,
        path,
        source,
    }
}

/// What robot `robot` would restore from the state directory `state`, read without changing
/// anything: its snapshot with the journal's later records on top (a void memory when it has
/// kept nothing yet).
pub fn restore(state: &Path, robot: u16) -> Result<Restored, PersistError> {
    let dir = Journal::dir_of(state, robot);
    let snapshot_path = dir.join("snapshot.bin");
    let (snapshot_seq, mut memory) = if snapshot_path.exists() {
        let bytes = std::fs::read(&snapshot_path).map_err(io("read", &snapshot_path))?;
        check_header(
            &snapshot_path,
            &bytes,
            SNAPSHOT_MAGIC,
            "snapshot",
            Some(robot),
        )?;
        let corrupt = |reason: String| PersistError::CorruptSnapshot {
            path: snapshot_path.clone(),
            reason,
        };
        let (payloads, damage) = unframe(&bytes[HEADER_LEN as usize..]);
        if let Some((_, why)) = damage {
            return Err(corrupt(why));
        }
        let [payload] = payloads.as_slice() else {
            return Err(corrupt(format!(
                "{} records instead of one",
                payloads.len()
            )));
        };
        let body: SnapshotBody =
            postcard::from_bytes(payload).map_err(|e| corrupt(e.to_string()))?;
        (body.seq, body.memory)
    } else {
        (0, ConceptualMemory::void())
    };

    let journal_path = dir.join("journal.bin");
    let existed = snapshot_path.exists() || journal_path.exists();
    let mut seq = snapshot_seq;
    let mut replayed = 0;
    let mut damage = None;
    if journal_path.exists() {
        let contents = read_journal(&journal_path, Some(robot))?;
        for e in contents.entries.iter().filter(|e| e.seq > snapshot_seq) {
            memory.apply(&e.change);
            seq = e.seq;
            replayed += 1;
        }
        damage = contents.damage;
    }
    Ok(Restored {
        memory,
        seq,
        snapshot_seq,
        replayed,
        damage,
        existed,
    })
}

/// A robot's journal, open for appending.
#[derive(Debug)]
pub struct Journal {
    dir: PathBuf,
    robot: u16,
    file: File,
    seq: u64,
    since_snapshot: usize,
    compact_every: usize,
    buf: Vec<u8>,
}

impl Journal {
    /// The directory of robot `robot`'s files under the state directory `state`.
    pub fn dir_of(state: &Path, robot: u16) -> PathBuf {
        state.join(format!("robot-{robot}"))
    }

    /// Opens (or starts) robot `robot`'s journal under `state` and restores its memory.
    /// `compact_every` records, the journal is compacted into a snapshot.
    pub fn open(
        state: &Path,
        robot: u16,
        compact_every: usize,
    ) -> Result<(Self, Restored), PersistError> {
        let dir = Self::dir_of(state, robot);
        std::fs::create_dir_all(&dir).map_err(|source| PersistError::Dir {
            path: dir.clone(),
            source,
        })?;
        let restored = restore(state, robot)?;
        let journal_path = dir.join("journal.bin");
        if let Some(d) = &restored.damage {
            // cut the damaged end off, so that what is appended next can be read back
            let file = OpenOptions::new()
                .write(true)
                .open(&journal_path)
                .map_err(io("open", &journal_path))?;
            file.set_len(d.offset)
                .map_err(io("truncate", &journal_path))?;
        }
        if !journal_path.exists() {
            let mut file = File::create(&journal_path).map_err(io("create", &journal_path))?;
            file.write_all(&header(JOURNAL_MAGIC, robot))
                .map_err(io("write", &journal_path))?;
        }
        let file = OpenOptions::new()
            .append(true)
            .open(&journal_path)
            .map_err(io("open", &journal_path))?;
        let journal = Self {
            dir,
            robot,
            file,
            seq: restored.seq,
            since_snapshot: restored.replayed,
            compact_every: compact_every.max(1),
            buf: Vec::with_capacity(256),
        };
        Ok((journal, restored))
    }

    /// The last record written.
    pub fn seq(&self) -> u64 {
        self.seq
    }

    /// Whether enough records have piled up since the last snapshot to compact.
    pub fn wants_compaction(&self) -> bool {
        self.since_snapshot >= self.compact_every
    }

    /// The journal file.
    pub fn path(&self) -> PathBuf {
        self.dir.join("journal.bin")
    }

    /// Appends `changes` in one write; call it before acting on them.
    pub fn append(&mut self, changes: &[Learned]) -> Result<(), PersistError> {
        if changes.is_empty() {
            return Ok(());
        }
        self.buf.clear();
        for change in changes {
            self.seq += 1;
            let entry = JournalEntry {
                seq: self.seq,
                change: *change,
            };
            let payload = postcard::to_allocvec(&entry).unwrap_or_default();
            frame(&payload, &mut self.buf);
        }
        self.since_snapshot += changes.len();
        let path = self.path();
        self.file
            .write_all(&self.buf)
            .map_err(|source| PersistError::Io {
                action: "append to",
                path,
                source,
            })
    }

    /// Writes `memory` (which must include every record appended) as the snapshot, then starts
    /// the journal afresh. Killed at any point, the files still restore to `memory`.
    pub fn compact(&mut self, memory: &ConceptualMemory) -> Result<(), PersistError> {
        let mut bytes = header(SNAPSHOT_MAGIC, self.robot).to_vec();
        let body = SnapshotBody {
            seq: self.seq,
            memory: memory.clone(),
        };
        frame(
            &postcard::to_allocvec(&body).unwrap_or_default(),
            &mut bytes,
        );
        let tmp = self.dir.join("snapshot.tmp");
        let snapshot = self.dir.join("snapshot.bin");
        {
            let mut f = File::create(&tmp).map_err(io("create", &tmp))?;
            f.write_all(&bytes).map_err(io("write", &tmp))?;
            f.sync_all().map_err(io("sync", &tmp))?;
        }
        std::fs::rename(&tmp, &snapshot).map_err(io("rename into place", &snapshot))?;
        File::open(&self.dir)
            .and_then(|d| d.sync_all())
            .map_err(io("sync", &self.dir))?;
        // the journal's records are all in the snapshot now; a kill before this truncation only
        // leaves records the next restore skips
        let journal = self.path();
        self.file
            .set_len(HEADER_LEN)
            .map_err(io("truncate", &journal))?;
        self.file
            .seek(SeekFrom::End(0))
            .map_err(io("seek", &journal))?;
        self.since_snapshot = 0;
        Ok(())
    }
}

/// Whether robot `robot` has anything stored under `state` (a restart rather than a birth).
pub fn has_memory(state: &Path, robot: u16) -> bool {
    let dir = Journal::dir_of(state, robot);
    let journal_has_records = std::fs::File::open(dir.join("journal.bin"))
        .and_then(|mut f| {
            let mut head = [0u8; HEADER_LEN as usize + 1];
            f.read(&mut head)
        })
        .is_ok_and(|n| n > HEADER_LEN as usize);
    journal_has_records || dir.join("snapshot.bin").exists()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::memory::{Place, PlaceGains};

    /// A fresh state directory for one test, removed when dropped (also when the test fails).
    struct Scratch(PathBuf);

    impl std::ops::Deref for Scratch {
        type Target = Path;
        fn deref(&self) -> &Path {
            &self.0
        }
    }

    impl AsRef<Path> for Scratch {
        fn as_ref(&self) -> &Path {
            &self.0
        }
    }

    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn scratch(tag: &str) -> Scratch {
        let d = std::env::temp_dir().join(format!("cirba-persist-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Scratch(d)
    }

    fn changes(n: u32) -> Vec<Learned> {
        (0..n)
            .map(|i| Learned::PlaceVisited {
                place: Place {
                    ix: i as i32 % 5,
                    iy: 0,
                },
                visits: i / 5 + 1,
                gains: PlaceGains {
                    kp: 2.5 + f64::from(i) * 0.01,
                    kd: 0.5,
                },
            })
            .collect()
    }

    fn replayed(list: &[Learned]) -> ConceptualMemory {
        let mut m = ConceptualMemory::void();
        for c in list {
            m.apply(c);
        }
        m
    }

    #[test]
    fn a_new_robot_starts_void_and_gets_back_what_it_journaled() {
        let state = scratch("roundtrip");
        let (mut j, r) = Journal::open(&state, 2, 1000).unwrap();
        assert!(r.memory.is_void() && r.seq == 0);
        let all = changes(12);
        j.append(&all[..5]).unwrap();
        j.append(&all[5..]).unwrap();
        drop(j);
        let (j, r) = Journal::open(&state, 2, 1000).unwrap();
        assert_eq!(r.memory, replayed(&all));
        assert_eq!((r.seq, r.replayed, j.seq()), (12, 12, 12));
        assert!(r.damage.is_none());
        assert!(has_memory(&state, 2) && !has_memory(&state, 3));
    }

    #[test]
    fn compaction_keeps_everything_and_empties_the_journal() {
        let state = scratch("compact");
        let (mut j, _) = Journal::open(&state, 1, 4).unwrap();
        let all = changes(10);
        j.append(&all[..6]).unwrap();
        assert!(j.wants_compaction());
        j.compact(&replayed(&all[..6])).unwrap();
        assert!(!j.wants_compaction());
        j.append(&all[6..]).unwrap();
        drop(j);
        let len = std::fs::metadata(Journal::dir_of(&state, 1).join("journal.bin"))
            .unwrap()
            .len();
        assert!(
            len < 200,
            "the journal holds only what came after the snapshot: {len} B"
        );
        let (_, r) = Journal::open(&state, 1, 4).unwrap();
        assert_eq!(r.memory, replayed(&all));
        assert_eq!((r.snapshot_seq, r.seq, r.replayed), (6, 10, 4));
    }

    #[test]
    fn a_torn_last_record_is_cut_off_with_a_report() {
        let state = scratch("torn");
        let (mut j, _) = Journal::open(&state, 1, 1000).unwrap();
        let all = changes(5);
        j.append(&all).unwrap();
        let path = j.path();
        drop(j);
        let full = std::fs::metadata(&path).unwrap().len();
        // killed in the middle of writing the last record
        let f = OpenOptions::new().write(true).open(&path).unwrap();
        f.set_len(full - 3).unwrap();
        let (mut j, r) = Journal::open(&state, 1, 1000).unwrap();
        assert_eq!(r.memory, replayed(&all[..4]));
        let d = r.damage.expect("the damage is reported");
        assert!(d.reason.contains("torn"), "{d:?}");
        // what is appended next reads back after the good records
        j.append(&all[4..]).unwrap();
        drop(j);
        let (_, r) = Journal::open(&state, 1, 1000).unwrap();
        assert_eq!(r.memory, replayed(&all));
        assert!(r.damage.is_none());
    }

    #[test]
    fn restore_reads_a_damaged_journal_without_changing_it() {
        let state = scratch("peek");
        let (mut j, _) = Journal::open(&state, 3, 1000).unwrap();
        let all = changes(4);
        j.append(&all).unwrap();
        let path = j.path();
        drop(j);
        let full = std::fs::metadata(&path).unwrap().len();
        let f = OpenOptions::new().write(true).open(&path).unwrap();
        f.set_len(full - 2).unwrap();
        let r = restore(&state, 3).unwrap();
        assert_eq!(r.memory, replayed(&all[..3]));
        assert!(r.damage.is_some());
        assert_eq!(std::fs::metadata(&path).unwrap().len(), full - 2);
        assert!(restore(&state, 9).unwrap().memory.is_void());
    }

    #[test]
    fn a_flipped_byte_is_caught_by_the_checksum() {
        let state = scratch("flip");
        let (mut j, _) = Journal::open(&state, 1, 1000).unwrap();
        let all = changes(6);
        j.append(&all).unwrap();
        let path = j.path();
        drop(j);
        let mut bytes = std::fs::read(&path).unwrap();
        let last = bytes.len() - 6;
        bytes[last] ^= 0x40;
        std::fs::write(&path, &bytes).unwrap();
        let (_, r) = Journal::open(&state, 1, 1000).unwrap();
        assert_eq!(
            r.memory,
            replayed(&all[..5]),
            "the damaged record is not taken"
        );
        assert!(r.damage.unwrap().reason.contains("checksum"));
    }

    #[test]
    fn a_corrupt_snapshot_is_an_error_naming_the_file() {
        let state = scratch("snap");
        let (mut j, _) = Journal::open(&state, 1, 1000).unwrap();
        j.append(&changes(3)).unwrap();
        j.compact(&replayed(&changes(3))).unwrap();
        drop(j);
        let snap = Journal::dir_of(&state, 1).join("snapshot.bin");
        let mut bytes = std::fs::read(&snap).unwrap();
        let mid = bytes.len() / 2;
        bytes[mid] ^= 1;
        std::fs::write(&snap, &bytes).unwrap();
        let e = Journal::open(&state, 1, 1000).unwrap_err();
        assert!(matches!(e, PersistError::CorruptSnapshot { .. }), "{e}");
        assert!(e.to_string().contains("snapshot.bin"), "{e}");
        assert!(snap.exists(), "the snapshot is left for inspection");
    }

    #[test]
    fn another_robots_journal_or_another_version_is_refused() {
        let state = scratch("foreign");
        let (mut j, _) = Journal::open(&state, 1, 1000).unwrap();
        j.append(&changes(2)).unwrap();
        drop(j);
        let mine = Journal::dir_of(&state, 1).join("journal.bin");
        let theirs = Journal::dir_of(&state, 2);
        std::fs::create_dir_all(&theirs).unwrap();
        std::fs::copy(&mine, theirs.join("journal.bin")).unwrap();
        let e = Journal::open(&state, 2, 1000).unwrap_err();
        assert!(
            e.to_string().contains("belongs to robot 1, not to robot 2"),
            "{e}"
        );

        let mut bytes = std::fs::read(&mine).unwrap();
        bytes[10] = 99; // the protocol version
        std::fs::write(&mine, &bytes).unwrap();
        let e = Journal::open(&state, 1, 1000).unwrap_err();
        assert!(e.to_string().contains("protocol 99"), "{e}");
        std::fs::write(&mine, b"not a journal at all").unwrap();
        let e = Journal::open(&state, 1, 1000).unwrap_err();
        assert!(e.to_string().contains("is not a CIRBA journal"), "{e}");
    }

    #[test]
    fn an_unusable_state_directory_is_an_error_naming_it() {
        let state = scratch("unusable");
        let blocker = state.join("a-file");
        std::fs::write(&blocker, b"x").unwrap();
        let e = Journal::open(&blocker, 1, 1000).unwrap_err();
        assert!(matches!(e, PersistError::Dir { .. }), "{e}");
        assert!(e.to_string().contains("a-file"), "{e}");
    }

    #[test]
    fn digests_tell_memories_apart() {
        let a = replayed(&changes(3));
        let b = replayed(&changes(4));
        assert_eq!(memory_digest(&a), memory_digest(&a.clone()));
        assert_ne!(memory_digest(&a), memory_digest(&b));
    }
}
