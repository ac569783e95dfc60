//! Nothing learned is lost: every change of conceptual memory is appended to a journal before
//! the robot acts on it, and now and then the memory is compacted into a snapshot.
//!
//! Files, in `<state>/robot-<id>/`:
//! - `journal.bin`: a 24-byte header (`CIRBAJNL`, format, encoding, robot id, and the sequence
//!   floor: every sequence number up to it was used before the file was written), then
//!   records, each a little-endian `u32` length, the postcard-encoded entry, and the CRC32 of
//!   those bytes;
//! - `snapshot.bin`: a 16-byte header (`CIRBASNP`) and one such record holding the whole
//!   memory and the last sequence number it includes;
//! - `snapshot.prev.bin`: the snapshot before it. The journal holds every record after the
//!   *previous* snapshot, so that a damaged snapshot costs nothing: the one before it and the
//!   journal hold all it held;
//! - `seq.reserve`: the highest sequence number reserved (with a CRC32): numbers are reserved
//!   a block at a time before any is used, so that a robot whose journal is lost still never
//!   numbers two records alike.
//!
//! On start the newest intact snapshot is loaded and the journal's later records replayed. A
//! damaged record costs that record alone: the reader finds the next intact one after it. The
//! damaged bytes are kept aside (`journal.damaged-<offset>.bin`, `snapshot.damaged-<n>.bin`)
//! for inspection, the journal is written again without them, and sequence numbers go on
//! above every number the damaged bytes could have held, so that none is used twice.
//!
//! A journal append is one `write` before the robot acts: it survives the process being killed
//! at any point. Snapshots and rewritten journals are written aside, fsynced and renamed;
//! appends are not fsynced, so a power cut may lose the last records the kernel had not yet
//! written.

mod frame;
mod store;

use std::path::{Path, PathBuf};

use formation::RobotId;
use serde::{Deserialize, Serialize};

use crate::memory::{ConceptualMemory, Learned};
pub use frame::{
    FRAME_OVERHEAD, JOURNAL_FORMAT, JOURNAL_HEADER, JOURNAL_MAGIC, SNAPSHOT_MAGIC, STATE_ENCODING,
    Scan, scan,
};
use frame::{Header, HeaderError, journal_header, read_header, snapshot_header};
pub use store::{DirStore, KILLED_MID_WRITE, MemStore, Store};

/// The journal's file name.
pub const JOURNAL: &str = "journal.bin";
/// The newest snapshot's file name.
pub const SNAPSHOT: &str = "snapshot.bin";
/// The snapshot before it.
pub const PREVIOUS_SNAPSHOT: &str = "snapshot.prev.bin";
/// The file that reserves sequence numbers: every number up to the one it holds may have been
/// used, whatever becomes of the journal and the snapshots.
pub const RESERVE: &str = "seq.reserve";
/// Sequence numbers reserved at a time: the reservation is written (and synced) again only
/// when a robot has used them up.
const RESERVE_BLOCK: u64 = 1024;
/// The first bytes of the reservation.
const RESERVE_MAGIC: &[u8; 8] = b"CIRBASEQ";

/// Largest journal payload a reader accepts: an entry is a few dozen bytes, and a tight bound
/// keeps the search for the next intact record after damage short.
pub const MAX_ENTRY: usize = 256;
/// Largest snapshot payload a reader accepts.
const MAX_SNAPSHOT: usize = 64 << 20;
/// The fewest bytes a framed journal entry takes: damaged bytes at the journal's end could
/// have held at most their length over this many records.
const MIN_FRAMED_ENTRY: usize = FRAME_OVERHEAD + 2;

/// Why a robot's memory could not be kept or restored.
#[derive(Debug, thiserror::Error)]
pub enum PersistError {
    /// The state directory cannot be created or used.
    #[error("cannot use the state directory {path}")]
    Dir {
        /// The directory.
        path: PathBuf,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
    /// A file cannot be read or written.
    #[error("cannot {action} {path}")]
    Io {
        /// What was being done.
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a journal or snapshot of this runtime: it is left as it is.
    #[error("{path} is not a CIRBA {kind} (it does not start with {magic:?}); it is left as it is")]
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
        "{path} is of format {format}, encoding {encoding}; this robot reads journals of format 1 and {JOURNAL_FORMAT}, snapshots of format 1, encoding {STATE_ENCODING}"
    )]
    WrongVersion {
        /// The file.
        path: PathBuf,
        /// Its format.
        format: u16,
        /// Its encoding.
        encoding: u16,
    },
}

/// One journal record.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JournalEntry {
    /// Increases with every record; a snapshot includes every record up to its own.
    pub seq: u64,
    /// The change.
    pub change: Learned,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SnapshotBody {
    seq: u64,
    memory: ConceptualMemory,
}

/// Bytes of a robot's files found damaged on restore.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// The file.
    pub file: String,
    /// Where the damaged bytes start, from the start of the file.
    pub offset: u64,
    /// How many bytes are damaged.
    pub len: u64,
    /// What was wrong where they start.
    pub reason: String,
    /// Intact records after them in the same file, all kept.
    pub records_after: usize,
    /// Where the damaged bytes were put aside, once they were.
    pub kept_as: Option<String>,
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: {} bytes at offset {} are damaged ({}); the {} intact records after them are kept",
            self.file, self.len, self.offset, self.reason, self.records_after
        )?;
        match &self.kept_as {
            Some(aside) => write!(f, "; the damaged bytes are kept in {aside}"),
            None => Ok(()),
        }
    }
}

/// What was restored on start.
#[derive(Debug, Clone, PartialEq)]
pub struct Restored {
    /// The memory.
    pub memory: ConceptualMemory,
    /// The last record it includes.
    pub seq: u64,
    /// The last record the snapshot it started from held (0: none).
    pub snapshot_seq: u64,
    /// Journal records replayed on top of the snapshot.
    pub replayed: usize,
    /// What was found damaged, file by file.
    pub damage: Vec<Damage>,
    /// Whether the robot had kept anything here before.
    pub existed: bool,
    /// The first sequence number the robot may use: above every one it ever used.
    pub next_seq: u64,
}

/// The FNV-1a hash of a memory's encoding: two memories with the same digest hold the same.
pub fn memory_digest(memory: &ConceptualMemory) -> u64 {
    let bytes = postcard::to_allocvec(memory).unwrap_or_default();
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// The directory of robot `robot`'s files under the state directory `state`.
pub fn robot_dir(state: &Path, robot: RobotId) -> PathBuf {
    state.join(format!("robot-{}", robot.get()))
}

/// A snapshot as read: intact, or damaged with the reason.
enum SnapshotRead {
    Missing,
    Intact(SnapshotBody),
    Damaged(Damage),
}

fn checked_header(
    store: &impl Store,
    name: &str,
    bytes: &[u8],
    magic: &'static [u8; 8],
    robot: RobotId,
) -> Result<Result<Header, HeaderError>, PersistError> {
    let header = read_header(bytes, magic);
    match header {
        Ok(h) if h.robot != robot.get() => Err(PersistError::WrongRobot {
            path: store.path_of(name),
            found: h.robot,
            expected: robot.get(),
        }),
        Err(HeaderError::Version { format, encoding }) => Err(PersistError::WrongVersion {
            path: store.path_of(name),
            format,
            encoding,
        }),
        other => Ok(other),
    }
}

fn read_snapshot(
    store: &impl Store,
    name: &str,
    robot: RobotId,
) -> Result<SnapshotRead, PersistError> {
    let Some(bytes) = store
        .read(name)
        .map_err(|e| io_err(store, "read", name, e))?
    else {
        return Ok(SnapshotRead::Missing);
    };
    let damaged = |reason: &str| {
        SnapshotRead::Damaged(Damage {
            file: name.to_string(),
            offset: 0,
            len: bytes.len() as u64,
            reason: reason.to_string(),
            records_after: 0,
            kept_as: None,
        })
    };
    let Ok(header) = checked_header(store, name, &bytes, SNAPSHOT_MAGIC, robot)? else {
        return Ok(damaged("its header is not a snapshot's"));
    };
    let body = &bytes[header.len..];
    let mut decoded = None;
    let scan = scan(body, MAX_SNAPSHOT, |p| {
        decoded = postcard::from_bytes::<SnapshotBody>(p).ok();
        decoded.is_some()
    });
    match (scan.records.len(), scan.damaged.first(), decoded) {
        (1, None, Some(body)) => Ok(SnapshotRead::Intact(body)),
        (_, Some(region), _) => Ok(damaged(&region.reason)),
        (n, None, _) => Ok(damaged(&format!("{n} records instead of one"))),
    }
}

/// A journal as read: its intact entries in order and its damaged stretches.
#[derive(Debug, Default)]
struct JournalRead {
    entries: Vec<JournalEntry>,
    damage: Vec<Damage>,
    seq_floor: u64,
    /// Records its damaged end could have held.
    tail_allowance: u64,
    /// It must be written again: damaged, empty, or of an older format.
    rewrite: bool,
    existed: bool,
}

fn decode_entry(payload: &[u8]) -> Option<JournalEntry> {
    postcard::from_bytes::<JournalEntry>(payload).ok()
}

fn read_journal_file(store: &impl Store, robot: RobotId) -> Result<JournalRead, PersistError> {
    let Some(bytes) = store
        .read(JOURNAL)
        .map_err(|e| io_err(store, "read", JOURNAL, e))?
    else {
        return Ok(JournalRead::default());
    };
    let mut read = JournalRead {
        existed: true,
        rewrite: true,
        ..JournalRead::default()
    };
    if bytes.is_empty() {
        read.damage.push(Damage {
            file: JOURNAL.to_string(),
            offset: 0,
            len: 0,
            reason: "the journal is empty, without even its header".to_string(),
            records_after: 0,
            kept_as: None,
        });
        return Ok(read);
    }
    let header = match checked_header(store, JOURNAL, &bytes, JOURNAL_MAGIC, robot)? {
        Ok(h) => h,
        Err(_) => {
            return Err(PersistError::NotOurs {
                path: store.path_of(JOURNAL),
                kind: "journal",
                magic: "CIRBAJNL",
            });
        }
    };
    read.seq_floor = header.seq_floor;
    let body = &bytes[header.len..];
    let scan = scan(body, MAX_ENTRY, |p| decode_entry(p).is_some());
    for found in &scan.records {
        if let Some(e) = decode_entry(&body[found.payload.clone()])
            && read.entries.last().is_none_or(|last| e.seq > last.seq)
        {
            read.entries.push(e);
        }
    }
    let last_intact_end = scan.records.last().map_or(0, |f| f.frame.end);
    for region in &scan.damaged {
        if region.bytes.start >= last_intact_end {
            read.tail_allowance += region.bytes.len().div_ceil(MIN_FRAMED_ENTRY) as u64;
        }
        read.damage.push(Damage {
            file: JOURNAL.to_string(),
            offset: (header.len + region.bytes.start) as u64,
            len: region.bytes.len() as u64,
            reason: region.reason.clone(),
            records_after: scan
                .records
                .iter()
                .filter(|f| f.frame.start >= region.bytes.end)
                .count(),
            kept_as: None,
        });
    }
    read.rewrite = header.format != JOURNAL_FORMAT || !read.damage.is_empty();
    Ok(read)
}

/// Everything a restore read, before it is put together.
struct Reading {
    current: SnapshotRead,
    previous: SnapshotRead,
    journal: JournalRead,
    /// The sequence numbers reserved before, if the reservation is intact.
    reserved: Option<u64>,
}

fn reservation(robot: RobotId, up_to: u64) -> Vec<u8> {
    let mut bytes = RESERVE_MAGIC.to_vec();
    bytes.extend_from_slice(&robot.get().to_le_bytes());
    bytes.extend_from_slice(&[0; 6]);
    bytes.extend_from_slice(&up_to.to_le_bytes());
    let crc = crc32fast::hash(&bytes);
    bytes.extend_from_slice(&crc.to_le_bytes());
    bytes
}

fn read_reservation(store: &impl Store, robot: RobotId) -> Result<Option<u64>, PersistError> {
    let Some(b) = store
        .read(RESERVE)
        .map_err(|e| io_err(store, "read", RESERVE, e))?
    else {
        return Ok(None);
    };
    // a damaged reservation, or another robot's, reserves nothing: the other files still
    // bound the numbers used
    let ours = b.len() == 28 && &b[..8] == RESERVE_MAGIC && b[8..10] == robot.get().to_le_bytes();
    if !ours || crc32fast::hash(&b[..24]).to_le_bytes() != b[24..28] {
        return Ok(None);
    }
    let mut n = [0u8; 8];
    n.copy_from_slice(&b[16..24]);
    Ok(Some(u64::from_le_bytes(n)))
}

fn read_all(store: &impl Store, robot: RobotId) -> Result<Reading, PersistError> {
    Ok(Reading {
        current: read_snapshot(store, SNAPSHOT, robot)?,
        previous: read_snapshot(store, PREVIOUS_SNAPSHOT, robot)?,
        journal: read_journal_file(store, robot)?,
        reserved: read_reservation(store, robot)?,
    })
}

impl Reading {
    /// The snapshot to start from: the newest intact one.
    fn base(&self) -> Option<&SnapshotBody> {
        [&self.current, &self.previous]
            .into_iter()
            .find_map(|s| match s {
                SnapshotRead::Intact(b) => Some(b),
                _ => None,
            })
    }

    fn restored(&self) -> Restored {
        let (mut memory, snapshot_seq) = self
            .base()
            .map_or((ConceptualMemory::void(), 0), |b| (b.memory.clone(), b.seq));
        let mut seq = snapshot_seq;
        let mut replayed = 0;
        for e in self.journal.entries.iter().filter(|e| e.seq > snapshot_seq) {
            memory.apply(&e.change);
            seq = e.seq;
            replayed += 1;
        }
        let snapshot_seqs = [&self.current, &self.previous]
            .into_iter()
            .filter_map(|s| match s {
                SnapshotRead::Intact(b) => Some(b.seq),
                _ => None,
            });
        let used = snapshot_seqs
            .chain(self.journal.entries.iter().map(|e| e.seq))
            .chain([self.journal.seq_floor, seq, self.reserved.unwrap_or(0)])
            .max()
            .unwrap_or(0);
        let mut damage: Vec<Damage> = [&self.current, &self.previous]
            .into_iter()
            .filter_map(|s| match s {
                SnapshotRead::Damaged(d) => Some(d.clone()),
                _ => None,
            })
            .collect();
        damage.extend(self.journal.damage.iter().cloned());
        let existed = self.journal.existed
            || !matches!(self.current, SnapshotRead::Missing)
            || !matches!(self.previous, SnapshotRead::Missing);
        Restored {
            memory,
            seq,
            snapshot_seq,
            replayed,
            damage,
            existed,
            next_seq: used + self.journal.tail_allowance + 1,
        }
    }

    /// The journal must hold every record after the previous snapshot, so that the newest
    /// one is never the only copy of anything; with no intact previous snapshot, every record
    /// it still has.
    fn journal_from(&self) -> u64 {
        match &self.previous {
            SnapshotRead::Intact(b) => b.seq,
            _ => 0,
        }
    }
}

/// The records of a journal's bytes that are intact, with where each one's frame lies in the
/// file; and the sequence number below which the file says every number was used.
pub fn journal_records(bytes: &[u8]) -> (Vec<(std::ops::Range<usize>, JournalEntry)>, u64) {
    let Ok(header) = read_header(bytes, JOURNAL_MAGIC) else {
        return (Vec::new(), 0);
    };
    let body = &bytes[header.len..];
    let found = scan(body, MAX_ENTRY, |p| decode_entry(p).is_some());
    let records = found
        .records
        .iter()
        .filter_map(|f| {
            let e = decode_entry(&body[f.payload.clone()])?;
            Some((header.len + f.frame.start..header.len + f.frame.end, e))
        })
        .collect();
    (records, header.seq_floor)
}

/// The memory and last sequence number an intact snapshot's bytes hold.
pub fn snapshot_contents(bytes: &[u8]) -> Option<(u64, ConceptualMemory)> {
    let header = read_header(bytes, SNAPSHOT_MAGIC).ok()?;
    let body = &bytes[header.len..];
    let mut decoded = None;
    let found = scan(body, MAX_SNAPSHOT, |p| {
        decoded = postcard::from_bytes::<SnapshotBody>(p).ok();
        decoded.is_some()
    });
    if found.records.len() != 1 || !found.damaged.is_empty() {
        return None;
    }
    decoded.map(|b| (b.seq, b.memory))
}

/// What robot `robot` would restore from `store`, read without changing anything.
pub fn restore_from(store: &impl Store, robot: RobotId) -> Result<Restored, PersistError> {
    Ok(read_all(store, robot)?.restored())
}

/// What robot `robot` would restore from the state directory `state`, read without changing
/// anything (a void memory when it has kept nothing yet).
pub fn restore(state: &Path, robot: RobotId) -> Result<Restored, PersistError> {
    restore_from(&DirStore::at(&robot_dir(state, robot)), robot)
}

/// A failure of `action` on the file `name` of `store`.
fn io_err(
    store: &impl Store,
    action: &'static str,
    name: &str,
    source: std::io::Error,
) -> PersistError {
    PersistError::Io {
        action,
        path: store.path_of(name),
        source,
    }
}

fn framed_entries<'a>(entries: impl IntoIterator<Item = &'a JournalEntry>) -> Vec<u8> {
    let mut out = Vec::new();
    for e in entries {
        frame::frame(&postcard::to_allocvec(e).unwrap_or_default(), &mut out);
    }
    out
}

/// A robot's journal, open for appending.
#[derive(Debug)]
pub struct Journal<S: Store> {
    store: S,
    robot: RobotId,
    next_seq: u64,
    /// The last record written (or restored).
    last_written: u64,
    /// The framed records after the newest snapshot: the journal keeps them when it is next
    /// compacted (that snapshot then becomes the previous one).
    kept: Vec<u8>,
    since_snapshot: usize,
    compact_every: usize,
    /// Every number up to this one is reserved: written down before any is used.
    reserved: u64,
    buf: Vec<u8>,
}

impl Journal<DirStore> {
    /// Opens (or starts) robot `robot`'s journal under the state directory `state` and
    /// restores its memory; `compact_every` records, it is compacted into a snapshot.
    pub fn open(
        state: &Path,
        robot: RobotId,
        compact_every: usize,
    ) -> Result<(Self, Restored), PersistError> {
        let dir = robot_dir(state, robot);
        let store =
            DirStore::open(&dir).map_err(|source| PersistError::Dir { path: dir, source })?;
        Self::open_in(store, robot, compact_every)
    }
}

impl<S: Store> Journal<S> {
    /// Opens robot `robot`'s journal in `store` and restores its memory. Damaged bytes are put
    /// aside and the journal written again without them before anything is appended.
    pub fn open_in(
        mut store: S,
        robot: RobotId,
        compact_every: usize,
    ) -> Result<(Self, Restored), PersistError> {
        let reading = read_all(&store, robot)?;
        let mut restored = reading.restored();
        let base = restored.snapshot_seq;
        let kept = framed_entries(reading.journal.entries.iter().filter(|e| e.seq > base));
        if reading.journal.rewrite || !reading.journal.existed || !restored.damage.is_empty() {
            set_damage_aside(&mut store, &mut restored.damage)?;
            let from = reading.journal_from();
            let mut bytes = journal_header(robot, restored.next_seq - 1).to_vec();
            bytes.extend(framed_entries(
                reading.journal.entries.iter().filter(|e| e.seq > from),
            ));
            store
                .replace(JOURNAL, &bytes)
                .map_err(|e| io_err(&store, "write", JOURNAL, e))?;
        }
        let mut journal = Self {
            store,
            robot,
            next_seq: restored.next_seq,
            last_written: restored.seq,
            kept,
            since_snapshot: restored.replayed,
            compact_every: compact_every.max(1),
            reserved: 0,
            buf: Vec::with_capacity(256),
        };
        journal.reserve(0)?;
        if !restored.damage.is_empty() || reading.base().is_some() {
            // whatever became of the files (a record whose journal copy was damaged, a journal
            // cut short at a record's boundary, which no reader can tell from a whole one, a
            // snapshot without its predecessor), everything restored is held twice again: the
            // snapshot it came from becomes the previous one
            journal.compact(&restored.memory)?;
        }
        Ok((journal, restored))
    }

    /// Reserves the numbers for `more` records to come, and a block beyond, before any is
    /// used: a robot whose journal is later lost (emptied, or cut before any snapshot) still
    /// never numbers two records alike.
    fn reserve(&mut self, more: u64) -> Result<(), PersistError> {
        let needed = self.next_seq.saturating_add(more).saturating_sub(1);
        if self.reserved >= needed && self.reserved > 0 {
            return Ok(());
        }
        let up_to = needed.saturating_add(RESERVE_BLOCK);
        self.store
            .replace(RESERVE, &reservation(self.robot, up_to))
            .map_err(|e| io_err(&self.store, "write", RESERVE, e))?;
        self.reserved = up_to;
        Ok(())
    }

    /// The last record written, or restored: what the robot has learned up to.
    pub fn seq(&self) -> u64 {
        self.last_written
    }

    /// Whether enough records have piled up since the last snapshot to compact.
    pub fn wants_compaction(&self) -> bool {
        self.since_snapshot >= self.compact_every
    }

    /// The journal file.
    pub fn path(&self) -> PathBuf {
        self.store.path_of(JOURNAL)
    }

    /// The store, for the simulator to look into.
    pub fn store(&self) -> &S {
        &self.store
    }

    /// The store, for the simulator to arm a fault in.
    pub fn store_mut(&mut self) -> &mut S {
        &mut self.store
    }

    /// The first sequence number not yet used.
    pub fn next_seq(&self) -> u64 {
        self.next_seq
    }

    /// The journal's store, once the journal is done with (its process has died).
    pub fn into_store(self) -> S {
        self.store
    }

    /// Appends `changes` in one write; call it before acting on them.
    pub fn append(&mut self, changes: &[Learned]) -> Result<(), PersistError> {
        if changes.is_empty() {
            return Ok(());
        }
        self.reserve(changes.len() as u64)?;
        self.buf.clear();
        for change in changes {
            let entry = JournalEntry {
                seq: self.next_seq,
                change: *change,
            };
            self.last_written = self.next_seq;
            self.next_seq += 1;
            let payload = postcard::to_allocvec(&entry).unwrap_or_default();
            frame::frame(&payload, &mut self.buf);
        }
        self.since_snapshot += changes.len();
        self.kept.extend_from_slice(&self.buf);
        let written = self.store.append(JOURNAL, &self.buf);
        written.map_err(|e| io_err(&self.store, "append to", JOURNAL, e))
    }

    /// Writes `memory` (which must include every record appended) as the newest snapshot; the
    /// one it replaces becomes the previous snapshot, and the journal keeps only the records
    /// after that one. Killed at any point, the files still restore to `memory`.
    pub fn compact(&mut self, memory: &ConceptualMemory) -> Result<(), PersistError> {
        let seq = self.last_written;
        let mut bytes = snapshot_header(self.robot).to_vec();
        let body = SnapshotBody {
            seq,
            memory: memory.clone(),
        };
        frame::frame(
            &postcard::to_allocvec(&body).unwrap_or_default(),
            &mut bytes,
        );
        let store = &mut self.store;
        store
            .rename(SNAPSHOT, PREVIOUS_SNAPSHOT)
            .map_err(|e| io_err(&*store, "rename", SNAPSHOT, e))?;
        store
            .replace(SNAPSHOT, &bytes)
            .map_err(|e| io_err(&*store, "write", SNAPSHOT, e))?;
        // the floor is every number used: damaged bytes may have held numbers above `seq`
        let mut journal = journal_header(self.robot, self.next_seq - 1).to_vec();
        journal.extend_from_slice(&self.kept);
        store
            .replace(JOURNAL, &journal)
            .map_err(|e| io_err(&*store, "write", JOURNAL, e))?;
        self.kept.clear();
        self.since_snapshot = 0;
        Ok(())
    }
}

/// Keeps the damaged bytes of every damage aside in their own files, and moves damaged
/// snapshots aside, so that nothing is lost that someone might yet read.
fn set_damage_aside(store: &mut impl Store, damage: &mut [Damage]) -> Result<(), PersistError> {
    let journal = store
        .read(JOURNAL)
        .map_err(|e| io_err(&*store, "read", JOURNAL, e))?;
    for d in damage.iter_mut().filter(|d| d.len > 0) {
        let stem = d.file.trim_end_matches(".bin");
        let aside = (0u32..)
            .map(|n| match n {
                0 => format!("{stem}.damaged-{}.bin", d.offset),
                n => format!("{stem}.damaged-{}-{n}.bin", d.offset),
            })
            .find(|name| store.read(name).is_ok_and(|f| f.is_none()))
            .unwrap_or_else(|| format!("{stem}.damaged.bin"));
        if d.file == JOURNAL {
            let start = usize::try_from(d.offset).unwrap_or(usize::MAX);
            let bytes = journal
                .as_deref()
                .and_then(|j| j.get(start..start.saturating_add(d.len as usize)))
                .unwrap_or_default();
            store
                .replace(&aside, bytes)
                .map_err(|e| io_err(&*store, "write", &aside, e))?;
        } else {
            let file = d.file.clone();
            store
                .rename(&file, &aside)
                .map_err(|e| io_err(&*store, "move aside", &file, e))?;
        }
        d.kept_as = Some(aside);
    }
    Ok(())
}

#[cfg(test)]
mod tests;
