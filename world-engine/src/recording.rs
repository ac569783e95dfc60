//! The recording of a run: every sensor frame the world sent and every actuation it applied,
//! tick by tick.
//!
//! The file is `CIRBAREC` followed by records, each a little-endian `u32` length and a
//! postcard-encoded [`Record`]. It holds simulated quantities only (no wall-clock stamps), so
//! that two lockstep runs with one seed and configuration give the same bytes.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::world::WorldEvent;

/// The first bytes of a recording.
pub const MAGIC: &[u8; 8] = b"CIRBAREC";
/// Version of the recording format.
pub const FORMAT_VERSION: u16 = 3;
/// Largest record a reader accepts: a guard against reading garbage as a length.
const MAX_RECORD: u32 = 64 << 20;

/// What a robot sensed on one tick (a sensor frame without its transport stamps).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    /// Robot id.
    pub robot: u16,
    /// Position, x.
    pub x: f64,
    /// Position, y.
    pub y: f64,
    /// Heading.
    pub theta: f64,
    /// Turn rate.
    pub omega: f64,
    /// Left eye.
    pub light_left: f64,
    /// Right eye.
    pub light_right: f64,
    /// Energy.
    pub energy: f64,
    /// Contact.
    pub bump: bool,
    /// Fed by light during the last tick.
    pub fed_by_light: bool,
    /// Open call, 0 if none.
    pub call: u32,
    /// Outcome reported: `(call, fed)`.
    pub outcome: Option<(u32, bool)>,
    /// Neighbours: `(id, dx, dy, theta)`.
    pub neighbours: Vec<(u16, f64, f64, f64)>,
}

/// What a robot commanded and decided on one tick (an actuation without its stamps).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActuationRecord {
    /// Robot id.
    pub robot: u16,
    /// Torque.
    pub torque: f64,
    /// Speed.
    pub speed: f64,
    /// The call answered, 0 if none.
    pub answering_call: u32,
    /// Activity code (robot-proc's `Activity`).
    pub activity: u8,
    /// Role code (ipc-types' `Role`).
    pub role: u8,
    /// Hungry.
    pub hungry: bool,
    /// Place `(ix, iy)`.
    pub place: (i32, i32),
    /// Visits to that place so far.
    pub place_visits: u32,
    /// Changes of conceptual memory this tick.
    pub learned: u32,
    /// Epoch (packed), 0 when solo.
    pub epoch: u64,
    /// Round applied.
    pub round: u64,
    /// Gains the controller used: `kp`.
    pub kp: f64,
    /// Gains the controller used: `kd`.
    pub kd: f64,
    /// Its own gains at the place: `kp`.
    pub own_kp: f64,
    /// Its own gains at the place: `kd`.
    pub own_kd: f64,
    /// `P_exp_light`.
    pub p_exp_light: f64,
    /// `P_exp_call`.
    pub p_exp_call: f64,
    /// `P_sl` of a decision this tick.
    pub p_sl: Option<f64>,
    /// `P_rsp` of a decision this tick.
    pub p_rsp: Option<f64>,
    /// The group's latest call verdict as this member applied it: `(call, respond, P_rsp)`.
    pub group_verdict: Option<(u32, bool, f64)>,
}

/// One control tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TickRecord {
    /// Tick number.
    pub tick: u64,
    /// Simulated time, seconds.
    pub time: f64,
    /// The frames sent, by robot id.
    pub frames: Vec<FrameRecord>,
    /// The actuations applied, by robot id.
    pub actuations: Vec<ActuationRecord>,
    /// What the world did when advancing from this tick.
    pub events: Vec<WorldEvent>,
    /// The robots present when it advanced (a robot found dead during the tick is not).
    pub present: Vec<u16>,
}

/// One record of the file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Record {
    /// First: what produced the run.
    Header {
        /// [`FORMAT_VERSION`].
        format: u16,
        /// The wire protocol version.
        protocol: u16,
        /// The seed.
        seed: u64,
        /// Robots configured.
        robots: u16,
        /// Control ticks per simulated second.
        control_hz: f64,
        /// The complete configuration, as TOML.
        config_toml: String,
    },
    /// A tick.
    Tick(TickRecord),
    /// A note from outside the world (a fault injected, say): `(tick, text)`.
    Note {
        /// The tick it was taken at.
        tick: u64,
        /// What happened.
        text: String,
    },
    /// Last: the run ended cleanly.
    End {
        /// Ticks run.
        ticks: u64,
        /// Simulated seconds.
        time: f64,
    },
}

/// Why a recording could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The OS refused.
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
    /// Shorter than its magic bytes: its world died before it wrote anything.
    #[error("{path} is empty: its world wrote nothing before it ended")]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// Not a recording, or of another format version.
    #[error("{path} is not a CIRBA recording of format {FORMAT_VERSION}")]
    NotARecording {
        /// The file.
        path: PathBuf,
    },
    /// A record could not be encoded or decoded.
    #[error("{path}: record {index} is corrupt: {detail}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Which record (0 is the header).
        index: usize,
        /// What is wrong.
        detail: String,
    },
}

/// Records a recorder keeps in its buffer at most: a world that dies loses no more than its
/// last ones, and the file is written in blocks rather than record by record.
pub const FLUSH_EVERY_RECORDS: usize = 16;

/// Appends records to a recording file.
#[derive(Debug)]
pub struct Recorder {
    out: BufWriter<File>,
    path: PathBuf,
    buf: Vec<u8>,
    count: usize,
}

impl Recorder {
    /// Creates (or truncates) `path` and writes the magic bytes.
    pub fn create(path: &Path) -> Result<Self, RecordingError> {
        let io = |source| RecordingError::Io {
            action: "create",
            path: path.to_path_buf(),
            source,
        };
        let file = File::create(path).map_err(io)?;
        let mut out = BufWriter::with_capacity(1 << 16, file);
        out.write_all(MAGIC).map_err(io)?;
        Ok(Self {
            out,
            path: path.to_path_buf(),
            buf: Vec::with_capacity(4096),
            count: 0,
        })
    }

    /// Appends one record.
    pub fn write(&mut self, record: &Record) -> Result<(), RecordingError> {
        self.buf.clear();
        let bytes = postcard::to_extend(record, std::mem::take(&mut self.buf)).map_err(|e| {
            RecordingError::Corrupt {
                path: self.path.clone(),
                index: self.count,
                detail: e.to_string(),
            }
        })?;
        let io = |source| RecordingError::Io {
            action: "write",
            path: self.path.clone(),
            source,
        };
        let len = u32::try_from(bytes.len()).unwrap_or(u32::MAX);
        self.out.write_all(&len.to_le_bytes()).map_err(io)?;
        self.out.write_all(&bytes).map_err(io)?;
        self.buf = bytes;
        self.count += 1;
        if self.count.is_multiple_of(FLUSH_EVERY_RECORDS) {
            self.flush()?;
        }
        Ok(())
    }

    /// Flushes what is buffered to the file.
    pub fn flush(&mut self) -> Result<(), RecordingError> {
        self.out.flush().map_err(|source| RecordingError::Io {
            action: "flush",
            path: self.path.clone(),
            source,
        })
    }
}

/// Reads every record of the recording at `path`.
pub fn read_recording(path: &Path) -> Result<Vec<Record>, RecordingError> {
    let (records, damage) = read_recording_until_damage(path)?;
    match damage {
        Some(e) => Err(e),
        None => Ok(records),
    }
}

/// Reads the records of the recording at `path` up to the first damaged one (a world killed
/// while it wrote leaves a torn end), and what was wrong there.
pub fn read_recording_until_damage(
    path: &Path,
) -> Result<(Vec<Record>, Option<RecordingError>), RecordingError> {
    let file = File::open(path).map_err(|source| RecordingError::Io {
        action: "open",
        path: path.to_path_buf(),
        source,
    })?;
    let mut input = BufReader::new(file);
    let not_ours = || RecordingError::NotARecording {
        path: path.to_path_buf(),
    };
    let mut magic = [0u8; 8];
    match input.read_exact(&mut magic) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
            return Err(RecordingError::Empty {
                path: path.to_path_buf(),
            });
        }
        Err(_) => return Err(not_ours()),
    }
    if &magic != MAGIC {
        return Err(not_ours());
    }
    let mut records = Vec::new();
    let mut buf = Vec::new();
    loop {
        let record = match next_record(&mut input, &mut buf) {
            Ok(Some(r)) => r,
            Ok(None) => return Ok((records, None)),
            Err(detail) => {
                let index = records.len();
                let path = path.to_path_buf();
                let e = RecordingError::Corrupt {
                    path,
                    index,
                    detail,
                };
                return Ok((records, Some(e)));
            }
        };
        let header = matches!(
            record,
            Record::Header {
                format: FORMAT_VERSION,
                ..
            }
        );
        if records.is_empty() && !header {
            return Err(not_ours());
        }
        records.push(record);
    }
}

/// The next record of `input`, `None` at a clean end; else what is wrong.
fn next_record(input: &mut impl Read, buf: &mut Vec<u8>) -> Result<Option<Record>, String> {
    let mut len = [0u8; 4];
    match input.read_exact(&mut len) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(None),
        Err(e) => return Err(e.to_string()),
    }
    let len = u32::from_le_bytes(len);
    if len > MAX_RECORD {
        return Err(format!("length {len} is implausible"));
    }
    buf.resize(len as usize, 0);
    input
        .read_exact(buf)
        .map_err(|e| format!("truncated ({e})"))?;
    postcard::from_bytes(buf)
        .map(Some)
        .map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> Record {
        Record::Header {
            format: FORMAT_VERSION,
            protocol: 1,
            seed: 7,
            robots: 3,
            control_hz: 100.0,
            config_toml: "[swarm]\n".to_string(),
        }
    }

    #[test]
    fn records_round_trip_through_a_file() {
        let dir = std::env::temp_dir().join(format!("cirba-rec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.bin");
        let tick = Record::Tick(TickRecord {
            tick: 4,
            time: 0.04,
            frames: vec![],
            actuations: vec![],
            events: vec![WorldEvent::CallRaised { call: 1 }],
            present: vec![1, 3],
        });
        let mut r = Recorder::create(&path).unwrap();
        for rec in [
            &header(),
            &tick,
            &Record::End {
                ticks: 5,
                time: 0.05,
            },
        ] {
            r.write(rec).unwrap();
        }
        r.flush().unwrap();
        let back = read_recording(&path).unwrap();
        assert_eq!(
            back,
            vec![
                header(),
                tick,
                Record::End {
                    ticks: 5,
                    time: 0.05
                }
            ]
        );

        std::fs::write(&path, b"not a recording").unwrap();
        assert!(matches!(
            read_recording(&path),
            Err(RecordingError::NotARecording { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn tick(tick: u64) -> Record {
        Record::Tick(TickRecord {
            tick,
            time: tick as f64 / 100.0,
            frames: vec![],
            actuations: vec![],
            events: vec![],
            present: vec![],
        })
    }

    #[test]
    fn a_world_that_dies_unflushed_loses_only_its_last_records_and_a_torn_end_is_named() {
        let dir = std::env::temp_dir().join(format!("cirba-rec-torn-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.bin");
        let mut r = Recorder::create(&path).unwrap();
        r.write(&header()).unwrap();
        for t in 0..40 {
            r.write(&tick(t)).unwrap();
        }
        // a SIGKILL: the buffer is never flushed
        std::mem::forget(r);
        let (kept, damage) = read_recording_until_damage(&path).unwrap();
        assert!(damage.is_none(), "{damage:?}");
        assert!(kept.len() + FLUSH_EVERY_RECORDS > 41, "{} kept", kept.len());

        let mut bytes = std::fs::read(&path).unwrap();
        bytes.truncate(bytes.len() - 3);
        std::fs::write(&path, &bytes).unwrap();
        let (torn, damage) = read_recording_until_damage(&path).unwrap();
        assert_eq!(torn.len(), kept.len() - 1);
        assert!(
            matches!(damage, Some(RecordingError::Corrupt { index, .. }) if index == torn.len()),
            "{damage:?}"
        );

        std::fs::write(&path, b"").unwrap();
        let empty = read_recording(&path);
        assert!(
            matches!(empty, Err(RecordingError::Empty { .. })),
            "{empty:?}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
