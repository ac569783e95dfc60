use super::*;
use crate::memory::{Place, PlaceGains};
use formation::RobotId;

/// Robot `n` of the tests' swarms.
fn rid(n: u16) -> RobotId {
    RobotId::new(n).expect("a robot id")
}

/// A fresh state directory for one test, removed when dropped (also when the test fails).
struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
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
                iy: i as i32,
            },
            visits: i / 5 + 1,
            gains: PlaceGains {
                kp: 2.5 + f64::from(i) * 0.01,
                kd: 0.5,
            },
        })
        .collect()
}

fn replayed<'a>(list: impl IntoIterator<Item = &'a Learned>) -> ConceptualMemory {
    let mut m = ConceptualMemory::void();
    for c in list {
        m.apply(c);
    }
    m
}

/// A journal in memory holding `n` records appended one by one, and the records.
fn journal_of(n: u32, compact_every: usize) -> (Journal<MemStore>, Vec<Learned>) {
    let (mut j, _) = Journal::open_in(MemStore::new(), rid(1), compact_every).unwrap();
    let all = changes(n);
    for c in &all {
        j.append(std::slice::from_ref(c)).unwrap();
    }
    (j, all)
}

/// Where record `seq` (from 1) of a journal of single appends begins, and its length.
fn record_span(store: &MemStore, seq: u64) -> (usize, usize) {
    let bytes = store.file(JOURNAL).unwrap();
    let body = &bytes[JOURNAL_HEADER..];
    let s = scan(body, MAX_ENTRY, |_| true);
    let f = &s.records[(seq - 1) as usize];
    (JOURNAL_HEADER + f.frame.start, f.frame.len())
}

#[test]
fn a_new_robot_starts_void_and_gets_back_what_it_journaled() {
    let state = scratch("roundtrip");
    let (mut j, r) = Journal::open(&state, rid(2), 1000).unwrap();
    assert!(r.memory.is_void() && r.seq == 0 && !r.existed);
    let all = changes(12);
    j.append(&all[..5]).unwrap();
    j.append(&all[5..]).unwrap();
    drop(j);
    let (j, r) = Journal::open(&state, rid(2), 1000).unwrap();
    assert_eq!(r.memory, replayed(&all));
    assert_eq!((r.seq, r.replayed, j.seq()), (12, 12, 12));
    assert!(
        r.next_seq > 12,
        "numbers go on above those used: {}",
        r.next_seq
    );
    assert!(r.damage.is_empty() && r.existed);
}

#[test]
fn compaction_keeps_everything_and_the_journal_keeps_what_came_after_the_previous_snapshot() {
    let (mut j, all) = journal_of(6, 4);
    assert!(j.wants_compaction());
    j.compact(&replayed(&all)).unwrap();
    assert!(!j.wants_compaction());
    let more = changes(10);
    j.append(&more[6..]).unwrap();
    j.compact(&replayed(&more)).unwrap();
    let store = j.store().clone();
    // the journal holds the records after the previous snapshot (6): 7..=10
    let after = restore_from(&store, rid(1)).unwrap();
    assert_eq!(after.memory, replayed(&more));
    assert_eq!((after.snapshot_seq, after.seq), (10, 10));
    assert!(after.next_seq > 10);
    let journal = store.file(JOURNAL).unwrap();
    let s = scan(&journal[JOURNAL_HEADER..], MAX_ENTRY, |_| true);
    assert_eq!(s.records.len(), 4);
}

#[test]
fn a_damaged_newest_snapshot_costs_nothing() {
    let (mut j, _) = journal_of(0, 1000);
    let all = changes(9);
    j.append(&all[..3]).unwrap();
    j.compact(&replayed(&all[..3])).unwrap();
    j.append(&all[3..6]).unwrap();
    j.compact(&replayed(&all[..6])).unwrap();
    j.append(&all[6..]).unwrap();
    let mut store = j.store().clone();
    let snap = store.file_mut(SNAPSHOT).unwrap();
    let mid = snap.len() / 2;
    snap[mid] ^= 0x01;
    let (j, r) = Journal::open_in(store, rid(1), 1000).unwrap();
    assert_eq!(
        r.memory,
        replayed(&all),
        "the previous snapshot and the journal hold it all"
    );
    assert_eq!((r.snapshot_seq, r.seq), (3, 9));
    assert!(r.next_seq > 9);
    assert_eq!(r.damage.len(), 1);
    assert_eq!(r.damage[0].file, SNAPSHOT);
    let aside = r.damage[0].kept_as.clone().expect("kept aside");
    assert!(j.store().file(&aside).is_some(), "{aside}");
    let fresh = snapshot_contents(j.store().file(SNAPSHOT).unwrap()).expect("a fresh snapshot");
    assert_eq!(
        fresh.1,
        replayed(&all),
        "the damaged one is moved out of the way and a fresh one holds it all"
    );
    // and it keeps working: compaction after it loses nothing
    let mut j = j;
    j.compact(&r.memory).unwrap();
    let again = restore_from(j.store(), rid(1)).unwrap();
    assert_eq!(again.memory, replayed(&all));
    assert!(again.damage.is_empty());
}

#[test]
fn a_flipped_byte_in_the_middle_costs_one_record_and_no_number_is_used_twice() {
    let (j, all) = journal_of(40, 1000);
    let mut store = j.store().clone();
    let (start, len) = record_span(&store, 20);
    store.file_mut(JOURNAL).unwrap()[start + len / 2] ^= 0x40;
    let (mut j, r) = Journal::open_in(store, rid(1), 1000).unwrap();
    let survivors: Vec<&Learned> = all
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != 19)
        .map(|(_, c)| c)
        .collect();
    assert_eq!(r.memory, replayed(survivors.iter().copied()));
    assert_eq!((r.seq, r.replayed), (40, 39));
    assert!(r.next_seq > 40);
    let d = &r.damage[0];
    assert_eq!(
        (d.file.as_str(), d.offset, d.len, d.records_after),
        (JOURNAL, start as u64, len as u64, 20)
    );
    let text = d.to_string();
    assert!(
        text.contains(&format!("{len} bytes at offset {start} are damaged")),
        "{text}"
    );
    assert!(
        text.contains("20 intact records after them are kept"),
        "{text}"
    );
    let aside = d.kept_as.clone().unwrap();
    assert_eq!(j.store().file(&aside).map(<[u8]>::len), Some(len));
    // the journal was written again without the damage; appends go on above 40
    j.append(&changes(41)[40..]).unwrap();
    let after = restore_from(j.store(), rid(1)).unwrap();
    assert!(after.damage.is_empty(), "{:?}", after.damage);
    assert!(after.seq > 40, "{after:?}");
    let mut kept: Vec<Learned> = survivors.into_iter().copied().collect();
    kept.push(changes(41)[40]);
    assert_eq!(after.memory, replayed(&kept));
}

#[test]
fn a_huge_length_in_the_first_record_costs_that_record_alone() {
    let (j, all) = journal_of(43, 1000);
    let mut store = j.store().clone();
    let journal = store.file_mut(JOURNAL).unwrap();
    journal[JOURNAL_HEADER..JOURNAL_HEADER + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    let r = restore_from(&store, rid(1)).unwrap();
    assert_eq!(r.memory, replayed(&all[1..]));
    assert_eq!((r.replayed, r.seq), (42, 43));
    assert!(r.damage[0].reason.contains("implausible"), "{:?}", r.damage);
}

#[test]
fn a_torn_end_is_cut_off_and_its_numbers_are_never_used_again() {
    let (mut j, all) = journal_of(5, 1000);
    j.store.cut_next_append(7);
    let e = j.append(&changes(6)[5..]).unwrap_err();
    assert!(e.to_string().contains("append to"), "{e}");
    let store = j.store().clone();
    let (mut j, r) = Journal::open_in(store, rid(1), 1000).unwrap();
    assert_eq!(r.memory, replayed(&all));
    assert_eq!(r.seq, 5);
    assert!(r.next_seq > 6, "6 may be in the torn bytes: {}", r.next_seq);
    j.append(&changes(7)[6..]).unwrap();
    let after = restore_from(j.store(), rid(1)).unwrap();
    assert!(after.seq > 6 && after.damage.is_empty());
}

#[test]
fn an_empty_journal_beside_a_good_snapshot_starts_from_the_snapshot() {
    let (mut j, all) = journal_of(5, 1000);
    j.compact(&replayed(&all)).unwrap();
    let mut store = j.store().clone();
    store.file_mut(JOURNAL).unwrap().clear();
    let (mut j, r) = Journal::open_in(store, rid(1), 1000).unwrap();
    assert_eq!(r.memory, replayed(&all));
    assert!(r.next_seq > 5);
    assert!(r.damage[0].reason.contains("empty"), "{:?}", r.damage);
    j.append(&changes(6)[5..]).unwrap();
    let after = restore_from(j.store(), rid(1)).unwrap();
    assert!(
        after.seq > 5 && after.memory == replayed(&changes(6)),
        "{after:?}"
    );
}

#[test]
fn a_journal_emptied_before_any_snapshot_never_gives_its_numbers_again() {
    let (j, _) = journal_of(7, 1000);
    let mut store = j.store().clone();
    store.file_mut(JOURNAL).unwrap().clear();
    let (_, r) = Journal::open_in(store, rid(1), 1000).unwrap();
    assert!(r.memory.is_void(), "nothing of it is left");
    assert!(
        r.next_seq > 7,
        "the reservation still knows 1..=7 were used: {}",
        r.next_seq
    );
}

#[test]
fn a_journal_of_the_first_format_is_read_and_written_again_in_the_new_one() {
    let all = changes(4);
    let mut old = frame::snapshot_header(RobotId::new(1).unwrap()).to_vec();
    old[..8].copy_from_slice(JOURNAL_MAGIC);
    old.extend(framed_entries(
        &all.iter()
            .enumerate()
            .map(|(i, c)| JournalEntry {
                seq: i as u64 + 1,
                change: *c,
            })
            .collect::<Vec<_>>(),
    ));
    let mut store = MemStore::new();
    store.replace(JOURNAL, &old).unwrap();
    let (j, r) = Journal::open_in(store, rid(1), 1000).unwrap();
    assert_eq!((r.memory, r.seq), (replayed(&all), 4));
    let header = read_header(j.store().file(JOURNAL).unwrap(), JOURNAL_MAGIC).unwrap();
    assert_eq!((header.format, header.seq_floor), (JOURNAL_FORMAT, 4));
}

#[test]
fn restore_reads_without_changing_anything() {
    let state = scratch("peek");
    let (mut j, _) = Journal::open(&state, rid(3), 1000).unwrap();
    j.append(&changes(4)).unwrap();
    let path = j.path();
    drop(j);
    let full = std::fs::metadata(&path).unwrap().len();
    let f = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
    f.set_len(full - 2).unwrap();
    let r = restore(&state, rid(3)).unwrap();
    assert_eq!(r.memory, replayed(&changes(3)));
    assert!(!r.damage.is_empty());
    assert_eq!(std::fs::metadata(&path).unwrap().len(), full - 2);
    assert!(restore(&state, rid(9)).unwrap().memory.is_void());
    assert!(!state.join("robot-9").exists(), "a look makes no directory");
}

#[test]
fn another_robots_journal_or_another_version_or_a_stranger_is_refused() {
    let state = scratch("foreign");
    let (mut j, _) = Journal::open(&state, rid(1), 1000).unwrap();
    j.append(&changes(2)).unwrap();
    drop(j);
    let mine = robot_dir(&state, rid(1)).join(JOURNAL);
    let theirs = robot_dir(&state, rid(2));
    std::fs::create_dir_all(&theirs).unwrap();
    std::fs::copy(&mine, theirs.join(JOURNAL)).unwrap();
    let e = Journal::open(&state, rid(2), 1000).unwrap_err();
    assert!(
        e.to_string().contains("belongs to robot 1, not to robot 2"),
        "{e}"
    );

    let mut bytes = std::fs::read(&mine).unwrap();
    bytes[10] = 99; // the encoding
    std::fs::write(&mine, &bytes).unwrap();
    let e = Journal::open(&state, rid(1), 1000).unwrap_err();
    assert!(e.to_string().contains("encoding 99"), "{e}");
    std::fs::write(&mine, b"not a journal at all").unwrap();
    let e = Journal::open(&state, rid(1), 1000).unwrap_err();
    assert!(e.to_string().contains("is not a CIRBA journal"), "{e}");
    assert_eq!(
        std::fs::read(&mine).unwrap(),
        b"not a journal at all",
        "left as it was"
    );
}

#[test]
fn an_unusable_state_directory_is_an_error_naming_it() {
    let state = scratch("unusable");
    let blocker = state.join("a-file");
    std::fs::write(&blocker, b"x").unwrap();
    let e = Journal::open(&blocker, rid(1), 1000).unwrap_err();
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
