//! The flight file: `CIRBAFLT`, a little-endian `u32` length, the postcard-encoded
//! [`Header`] and its CRC-32, then one record per call the process made on its member: a
//! varint length (held at three bytes) and a byte that checks it, the call (its time as the
//! step from the call before) with what came back, and the CRC-32 of the two. A process
//! killed mid-write leaves a torn last record, which a reader leaves out and says so.

use std::borrow::Cow;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use formation::MemberSet;
use ipc_types::Origin;
use serde::{Deserialize, Serialize};

use crate::squeeze::{put_squeezed, put_varint, take_squeezed, take_varint};

/// The first bytes of a flight file.
pub const MAGIC: &[u8; 8] = b"CIRBAFLT";
/// Version of the flight format.
pub const FORMAT_VERSION: u16 = 5;
/// Largest message or header a reader accepts: a guard against reading garbage as a length.
pub const MAX_MESSAGE: usize = 16 << 20;
/// Longest record a reader takes: a call with two of the largest messages, with room.
const MAX_RECORD: usize = 64 << 10;
/// Bytes a writer gathers before it writes them out: a killed robot loses at most these, or
/// what it recorded in the last [`WRITE_PERIOD_NS`], whichever is less.
const WRITE_BLOCK: usize = 16 << 10;
/// Longest a recorded call waits in the writer's buffer (a quiet robot's last moments).
const WRITE_PERIOD_NS: u64 = 20_000_000;
const END_TAG: u8 = 0xff;

/// A robot's state directory's files, `(name, bytes)`, by name.
pub type StateFiles = Vec<(String, Vec<u8>)>;

/// What a robot process started from: enough to build the same member again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// [`FORMAT_VERSION`].
    pub format: u16,
    /// The wire protocol of its messages.
    pub protocol: u16,
    /// The robot.
    pub robot: u16,
    /// Whether it rejoined a swarm under way (a restart).
    pub rejoin: bool,
    /// Its process id.
    pub pid: u32,
    /// When it started (CLOCK_MONOTONIC ns).
    pub started_ns: u64,
    /// CLOCK_REALTIME at `started_ns`, for tools that show wall-clock time.
    pub started_unix_ns: u64,
    /// The seed of its moods.
    pub mood_seed: u64,
    /// The swarm's configuration, as TOML.
    pub config_toml: String,
    /// The files of its state directory when it started, by name; `None` if it kept none.
    pub state: Option<StateFiles>,
}

/// A call the process made on its member, with the message bytes as `B`.
#[derive(Debug, Clone, PartialEq)]
pub enum Call<B> {
    /// A sensor frame, from its publisher.
    Frame(Input<B>),
    /// A relay.
    Relay(Input<B>),
    /// A broadcast.
    Broadcast(Input<B>),
    /// A heartbeat.
    Heartbeat(Input<B>),
    /// A listing of the robots alive.
    Listing {
        /// The robots alive.
        alive: MemberSet,
        /// When.
        now_ns: u64,
    },
    /// The member's housekeeping.
    Timeout {
        /// When.
        now_ns: u64,
    },
    /// The robot leaves.
    Leave {
        /// When.
        now_ns: u64,
    },
    /// The process asked for the next frame to publish.
    Poll {
        /// When.
        now_ns: u64,
    },
}

/// A message handed to the member: who published it, when it was taken, its bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct Input<B> {
    /// The identity its publisher holds.
    pub from: Origin,
    /// When it was handed over (CLOCK_MONOTONIC ns).
    pub now_ns: u64,
    /// The message's bytes.
    pub bytes: B,
}

/// What a call gave back.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome<B> {
    /// Done, nothing dropped.
    Taken,
    /// The message was dropped, for this reason ([`robot_mind::brain::Rejected::kind`]).
    Dropped(Cow<'static, str>),
    /// Nothing left to publish.
    Nothing,
    /// A relay to `to`.
    Relay {
        /// The next hop.
        to: u16,
        /// Whether it starts a round.
        starts_round: bool,
        /// The frame, before the process stamps its hop.
        bytes: B,
    },
    /// A broadcast, and whom to wake.
    Broadcast {
        /// The robots woken.
        tell: MemberSet,
        /// The frame, before the process stamps it.
        bytes: B,
    },
    /// An answer to the world.
    Actuation(B),
    /// A heartbeat.
    Heartbeat(B),
    /// A round report.
    Report(B),
}

impl<B> Outcome<B> {
    /// The same outcome with its bytes as `f` makes them.
    pub fn map<'a, C>(&'a self, f: impl Fn(&'a B) -> C) -> Outcome<C> {
        match self {
            Outcome::Taken => Outcome::Taken,
            Outcome::Dropped(k) => Outcome::Dropped(k.clone()),
            Outcome::Nothing => Outcome::Nothing,
            Outcome::Relay {
                to,
                starts_round,
                bytes,
            } => Outcome::Relay {
                to: *to,
                starts_round: *starts_round,
                bytes: f(bytes),
            },
            Outcome::Broadcast { tell, bytes } => Outcome::Broadcast {
                tell: *tell,
                bytes: f(bytes),
            },
            Outcome::Actuation(b) => Outcome::Actuation(f(b)),
            Outcome::Heartbeat(b) => Outcome::Heartbeat(f(b)),
            Outcome::Report(b) => Outcome::Report(f(b)),
        }
    }
}

impl<B> Call<B> {
    /// The same call with its bytes as `f` makes them.
    pub fn map<'a, C>(&'a self, f: impl Fn(&'a B) -> C) -> Call<C> {
        let input = |i: &'a Input<B>| Input {
            from: i.from,
            now_ns: i.now_ns,
            bytes: f(&i.bytes),
        };
        match self {
            Call::Frame(i) => Call::Frame(input(i)),
            Call::Relay(i) => Call::Relay(input(i)),
            Call::Broadcast(i) => Call::Broadcast(input(i)),
            Call::Heartbeat(i) => Call::Heartbeat(input(i)),
            Call::Listing { alive, now_ns } => Call::Listing {
                alive: *alive,
                now_ns: *now_ns,
            },
            Call::Timeout { now_ns } => Call::Timeout { now_ns: *now_ns },
            Call::Leave { now_ns } => Call::Leave { now_ns: *now_ns },
            Call::Poll { now_ns } => Call::Poll { now_ns: *now_ns },
        }
    }

    /// When the call was made.
    pub fn now_ns(&self) -> u64 {
        match self {
            Call::Frame(i) | Call::Relay(i) | Call::Broadcast(i) | Call::Heartbeat(i) => i.now_ns,
            Call::Listing { now_ns, .. }
            | Call::Timeout { now_ns }
            | Call::Leave { now_ns }
            | Call::Poll { now_ns } => *now_ns,
        }
    }

    /// Its name, for reports.
    pub fn name(&self) -> &'static str {
        match self {
            Call::Frame(_) => "sensor frame",
            Call::Relay(_) => "relay",
            Call::Broadcast(_) => "broadcast",
            Call::Heartbeat(_) => "heartbeat",
            Call::Listing { .. } => "listing",
            Call::Timeout { .. } => "timeout",
            Call::Leave { .. } => "leave",
            Call::Poll { .. } => "poll",
        }
    }
}

/// One recorded call, as read back.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// The call.
    pub call: Call<Vec<u8>>,
    /// What it gave back.
    pub outcome: Outcome<Vec<u8>>,
}

/// How a flight file ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// The robot stopped cleanly and closed its record.
    Closed,
    /// The record stops short: the process was killed (its last unwritten block is lost).
    Cut {
        /// Bytes after the last whole record.
        torn_bytes: usize,
    },
}

/// A flight file, read.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightLog {
    /// What the robot started from.
    pub header: Header,
    /// Every call recorded, in order.
    pub entries: Vec<Entry>,
    /// How the file ended.
    pub ending: Ending,
}

/// Why a flight file could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum FlightError {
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
    /// A call too long for a record: the recording stops, as it does when a write fails.
    #[error("{path}: a {call} too long for a record; the recording stops here")]
    TooLong {
        /// The file.
        path: PathBuf,
        /// Which call.
        call: &'static str,
    },
    /// Not a flight file, or of another format.
    #[error("{path} is not a CIRBA flight record of format {FORMAT_VERSION}")]
    NotAFlight {
        /// The file.
        path: PathBuf,
    },
    /// Its header or a record in the middle is damaged.
    #[error("{path}: {what} is damaged (at byte {offset})")]
    Damaged {
        /// The file.
        path: PathBuf,
        /// The header, or which record.
        what: String,
        /// Where.
        offset: usize,
    },
}

fn origin_code(from: Origin) -> u64 {
    match from {
        Origin::World => 0,
        Origin::Unknown => 1,
        Origin::Robot(n) => 2 + u64::from(n),
    }
}

fn origin_of(code: u64) -> Option<Origin> {
    Some(match code {
        0 => Origin::World,
        1 => Origin::Unknown,
        n => Origin::Robot(u16::try_from(n - 2).ok()?),
    })
}

/// The call's tag in a record.
fn call_tag<B>(call: &Call<B>) -> u8 {
    match call {
        Call::Frame(_) => 1,
        Call::Relay(_) => 2,
        Call::Broadcast(_) => 3,
        Call::Heartbeat(_) => 4,
        Call::Listing { .. } => 5,
        Call::Timeout { .. } => 6,
        Call::Leave { .. } => 7,
        Call::Poll { .. } => 8,
    }
}

/// `now_ns` as its step from `last_ns`, zigzagged: calls come microseconds apart, and an
/// absolute clock reading would cost nine bytes a call.
fn time_step(now_ns: u64, last_ns: u64) -> u64 {
    let step = now_ns.wrapping_sub(last_ns) as i64;
    ((step << 1) ^ (step >> 63)) as u64
}

/// The clock reading [`time_step`] made `zigzag` of.
fn time_after(last_ns: u64, zigzag: u64) -> u64 {
    let step = ((zigzag >> 1) as i64) ^ -((zigzag & 1) as i64);
    last_ns.wrapping_add(step as u64)
}

/// Appends one call and its outcome to `out`, without the record's length; `last_ns` is the
/// time of the call before it (0 for the first).
fn encode_entry(out: &mut Vec<u8>, call: &Call<&[u8]>, outcome: &Outcome<&[u8]>, last_ns: u64) {
    out.push(call_tag(call));
    put_varint(out, time_step(call.now_ns(), last_ns));
    match call {
        Call::Frame(i) | Call::Relay(i) | Call::Broadcast(i) | Call::Heartbeat(i) => {
            put_varint(out, origin_code(i.from));
            put_squeezed(out, i.bytes);
        }
        Call::Listing { alive, .. } => put_set(out, *alive),
        Call::Timeout { .. } | Call::Leave { .. } | Call::Poll { .. } => {}
    }
    encode_outcome(out, outcome);
}

fn encode_outcome(out: &mut Vec<u8>, outcome: &Outcome<&[u8]>) {
    match outcome {
        Outcome::Taken => out.push(0),
        Outcome::Dropped(kind) => {
            out.push(1);
            put_squeezed(out, kind.as_bytes());
        }
        Outcome::Nothing => out.push(2),
        Outcome::Relay {
            to,
            starts_round,
            bytes,
        } => {
            out.push(3);
            put_varint(out, u64::from(*to));
            out.push(u8::from(*starts_round));
            put_squeezed(out, bytes);
        }
        Outcome::Broadcast { tell, bytes } => {
            out.push(4);
            put_set(out, *tell);
            put_squeezed(out, bytes);
        }
        Outcome::Actuation(b) => tagged(out, 5, b),
        Outcome::Heartbeat(b) => tagged(out, 6, b),
        Outcome::Report(b) => tagged(out, 7, b),
    }
}

/// A set of robots, word by word.
fn put_set(out: &mut Vec<u8>, set: MemberSet) {
    for word in set.words() {
        put_varint(out, word);
    }
}

fn take_set(bytes: &[u8], at: &mut usize) -> Option<MemberSet> {
    let mut words = [0u64; MemberSet::WORDS];
    for word in &mut words {
        *word = take_varint(bytes, at)?;
    }
    Some(MemberSet::from_words(words))
}

fn tagged(out: &mut Vec<u8>, tag: u8, bytes: &[u8]) {
    out.push(tag);
    put_squeezed(out, bytes);
}

/// Reads one call and its outcome from a record's bytes, the call before it made at
/// `last_ns`; `None` if they are not one.
fn decode_entry(bytes: &[u8], last_ns: u64) -> Option<Entry> {
    let mut at = 0;
    let call = decode_call(bytes, &mut at, last_ns)?;
    let outcome = decode_outcome(bytes, &mut at)?;
    (at == bytes.len()).then_some(Entry { call, outcome })
}

fn decode_call(bytes: &[u8], at: &mut usize, last_ns: u64) -> Option<Call<Vec<u8>>> {
    let tag = *bytes.get(*at)?;
    *at += 1;
    let now_ns = time_after(last_ns, take_varint(bytes, at)?);
    let input = |at: &mut usize| -> Option<Input<Vec<u8>>> {
        let from = origin_of(take_varint(bytes, at)?)?;
        let bytes = take_squeezed(bytes, at)?;
        Some(Input {
            from,
            now_ns,
            bytes,
        })
    };
    Some(match tag {
        1 => Call::Frame(input(at)?),
        2 => Call::Relay(input(at)?),
        3 => Call::Broadcast(input(at)?),
        4 => Call::Heartbeat(input(at)?),
        5 => Call::Listing {
            alive: take_set(bytes, at)?,
            now_ns,
        },
        6 => Call::Timeout { now_ns },
        7 => Call::Leave { now_ns },
        8 => Call::Poll { now_ns },
        _ => return None,
    })
}

fn decode_outcome(bytes: &[u8], at: &mut usize) -> Option<Outcome<Vec<u8>>> {
    let tag = *bytes.get(*at)?;
    *at += 1;
    Some(match tag {
        0 => Outcome::Taken,
        1 => Outcome::Dropped(Cow::Owned(
            String::from_utf8(take_squeezed(bytes, at)?).ok()?,
        )),
        2 => Outcome::Nothing,
        3 => {
            let to = u16::try_from(take_varint(bytes, at)?).ok()?;
            let starts_round = match *bytes.get(*at)? {
                0 => false,
                1 => true,
                _ => return None,
            };
            *at += 1;
            Outcome::Relay {
                to,
                starts_round,
                bytes: take_squeezed(bytes, at)?,
            }
        }
        4 => Outcome::Broadcast {
            tell: take_set(bytes, at)?,
            bytes: take_squeezed(bytes, at)?,
        },
        5 => Outcome::Actuation(take_squeezed(bytes, at)?),
        6 => Outcome::Heartbeat(take_squeezed(bytes, at)?),
        7 => Outcome::Report(take_squeezed(bytes, at)?),
        _ => return None,
    })
}

/// Bytes a record's length takes: a LEB128 varint held at three bytes (the continuation bit
/// set on the first two), so that the body is encoded in place after it, with no copy.
const LENGTH_BYTES: usize = 3;
const _: () = assert!(MAX_RECORD < 1 << (7 * LENGTH_BYTES));
/// The record's head: its length, and a byte that checks the length. A flipped bit in the
/// length would otherwise read as a record running past the end, a kill's torn record.
const HEAD_BYTES: usize = LENGTH_BYTES + 1;

/// The byte that checks a record's length bytes: any one flipped bit among the four changes it.
fn length_check(length: [u8; LENGTH_BYTES]) -> u8 {
    !(length[0] ^ length[1].rotate_left(1) ^ length[2].rotate_left(2))
}

/// A record's length from its head; `None` when the head is not one the writer wrote.
fn record_length(head: [u8; HEAD_BYTES]) -> Option<usize> {
    let length = [head[0], head[1], head[2]];
    let continued = length.map(|b| b & 0x80);
    if continued != [0x80, 0x80, 0] || length_check(length) != head[LENGTH_BYTES] {
        return None;
    }
    Some(
        length
            .iter()
            .rev()
            .fold(0, |len, b| len << 7 | usize::from(b & 0x7f)),
    )
}

/// Appends a record as the file holds it: the body's length, the body as `body` writes it, and
/// its CRC-32 (little-endian), so that damage anywhere is found, not only where it breaks the
/// decoding. A body longer than any record is taken back: `false`.
fn put_record(out: &mut Vec<u8>, body: impl FnOnce(&mut Vec<u8>)) -> bool {
    let start = out.len();
    out.extend_from_slice(&[0; HEAD_BYTES]);
    body(out);
    let len = out.len() - start - HEAD_BYTES;
    if len > MAX_RECORD {
        out.truncate(start);
        return false;
    }
    let mut length = [0u8; LENGTH_BYTES];
    for (i, byte) in length.iter_mut().enumerate() {
        let more = if i + 1 < LENGTH_BYTES { 0x80 } else { 0 };
        *byte = ((len >> (7 * i)) & 0x7f) as u8 | more;
    }
    out[start..start + LENGTH_BYTES].copy_from_slice(&length);
    out[start + LENGTH_BYTES] = length_check(length);
    let crc = crc32fast::hash(&out[start + HEAD_BYTES..]);
    out.extend_from_slice(&crc.to_le_bytes());
    true
}

/// Writes a flight file, block by block. A write that fails stops the recording, never the
/// robot: [`FlightWriter::take_error`] says why, once.
#[derive(Debug)]
pub struct FlightWriter {
    sink: Sink,
    /// Whole records not yet written out.
    block: Vec<u8>,
    /// When the block was last written out (CLOCK_MONOTONIC ns of the call).
    written_ns: u64,
    /// When the last call recorded was made.
    last_ns: u64,
}

/// The file being written, until a write fails.
#[derive(Debug)]
struct Sink {
    out: Option<File>,
    path: PathBuf,
    error: Option<FlightError>,
}

impl Sink {
    fn write(&mut self, bytes: &[u8]) {
        let Some(out) = self.out.as_mut() else {
            return;
        };
        if let Err(source) = out.write_all(bytes) {
            self.stop(FlightError::Io {
                action: "write",
                path: self.path.clone(),
                source,
            });
        }
    }

    fn stop(&mut self, error: FlightError) {
        self.out = None;
        self.error = Some(error);
    }
}

/// The name of the flight file of robot `robot`'s process started at `started_ns`.
pub fn flight_file_name(robot: u16, started_ns: u64) -> String {
    format!("robot-{robot}-{started_ns}.flight")
}

/// The start of the process whose flight file is called `name` ([`flight_file_name`]).
pub fn started_of_name(name: &str) -> Option<u64> {
    name.strip_suffix(".flight")?
        .rsplit('-')
        .next()?
        .parse()
        .ok()
}

impl FlightWriter {
    /// Makes directory `dir` if missing and starts the record of `header`'s process in it,
    /// under its [`flight_file_name`].
    pub fn create_in(dir: &Path, header: &Header) -> Result<Self, FlightError> {
        std::fs::create_dir_all(dir).map_err(|source| FlightError::Io {
            action: "make",
            path: dir.to_path_buf(),
            source,
        })?;
        let name = flight_file_name(header.robot, header.started_ns);
        Self::create(&dir.join(name), header)
    }

    /// Makes `path` (never replacing a file) and writes `header` into it.
    pub fn create(path: &Path, header: &Header) -> Result<Self, FlightError> {
        let io = |action| {
            move |source| FlightError::Io {
                action,
                path: path.to_path_buf(),
                source,
            }
        };
        let head = postcard::to_allocvec(header).map_err(|_| FlightError::Damaged {
            path: path.to_path_buf(),
            what: "the header".into(),
            offset: MAGIC.len(),
        })?;
        let mut file = File::options()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(io("create"))?;
        let len = u32::try_from(head.len()).unwrap_or(u32::MAX);
        let mut start = Vec::with_capacity(MAGIC.len() + 8 + head.len());
        start.extend_from_slice(MAGIC);
        start.extend_from_slice(&len.to_le_bytes());
        start.extend_from_slice(&head);
        start.extend_from_slice(&crc32fast::hash(&head).to_le_bytes());
        file.write_all(&start).map_err(io("write"))?;
        Ok(Self {
            sink: Sink {
                out: Some(file),
                path: path.to_path_buf(),
                error: None,
            },
            block: Vec::with_capacity(2 * WRITE_BLOCK),
            written_ns: 0,
            last_ns: 0,
        })
    }

    /// Appends one call and its outcome.
    pub fn write(&mut self, call: &Call<&[u8]>, outcome: &Outcome<&[u8]>) {
        if self.sink.out.is_none() {
            return;
        }
        let last_ns = self.last_ns;
        if !put_record(&mut self.block, |out| {
            encode_entry(out, call, outcome, last_ns)
        }) {
            let error = FlightError::TooLong {
                path: self.sink.path.clone(),
                call: call.name(),
            };
            self.sink.stop(error);
            return;
        }
        let now = call.now_ns();
        self.last_ns = now;
        if self.block.len() >= WRITE_BLOCK || now >= self.written_ns.saturating_add(WRITE_PERIOD_NS)
        {
            self.write_out();
            self.written_ns = now;
        }
    }

    fn write_out(&mut self) {
        self.sink.write(&self.block);
        self.block.clear();
    }

    /// Closes the record: an end mark, and everything written out.
    pub fn close(&mut self) {
        put_record(&mut self.block, |out| out.push(END_TAG));
        self.cut();
    }

    /// Writes out what is gathered and lets the file go, with no end mark.
    fn cut(&mut self) {
        self.write_out();
        self.sink.out = None;
    }

    /// Why the recording stopped, the first time it is asked.
    pub fn take_error(&mut self) -> Option<FlightError> {
        self.sink.error.take()
    }
}

/// Reads the flight file at `path`.
pub fn read_flight(path: &Path) -> Result<FlightLog, FlightError> {
    let bytes = std::fs::read(path).map_err(|source| FlightError::Io {
        action: "read",
        path: path.to_path_buf(),
        source,
    })?;
    parse_flight(&bytes).map_err(|e| e.at(path))
}

/// What is wrong with a flight file's bytes, before its path is known.
#[derive(Debug)]
pub enum ParseError {
    /// Not a flight file.
    NotAFlight,
    /// Damaged at `offset`.
    Damaged {
        /// The header, or which record.
        what: String,
        /// Where.
        offset: usize,
    },
}

impl ParseError {
    fn at(self, path: &Path) -> FlightError {
        let path = path.to_path_buf();
        match self {
            ParseError::NotAFlight => FlightError::NotAFlight { path },
            ParseError::Damaged { what, offset } => FlightError::Damaged { path, what, offset },
        }
    }
}

/// Reads a flight file's bytes.
pub fn parse_flight(bytes: &[u8]) -> Result<FlightLog, ParseError> {
    if bytes.len() < MAGIC.len() + 4 || &bytes[..MAGIC.len()] != MAGIC {
        return Err(ParseError::NotAFlight);
    }
    let len_at = MAGIC.len();
    let head_len = u32::from_le_bytes([
        bytes[len_at],
        bytes[len_at + 1],
        bytes[len_at + 2],
        bytes[len_at + 3],
    ]) as usize;
    let head_at = len_at + 4;
    let damaged_header = || ParseError::Damaged {
        what: "the header".into(),
        offset: head_at,
    };
    let head = bytes
        .get(head_at..head_at.saturating_add(head_len))
        .ok_or_else(damaged_header)?;
    let crc_at = head_at + head_len;
    let crc = bytes.get(crc_at..crc_at + 4).ok_or_else(damaged_header)?;
    let header: Header = postcard::from_bytes(head).map_err(|_| damaged_header())?;
    if header.format != FORMAT_VERSION {
        return Err(ParseError::NotAFlight);
    }
    if crc32fast::hash(head).to_le_bytes() != crc {
        return Err(damaged_header());
    }
    let (entries, ending) = parse_entries(bytes, crc_at + 4)?;
    Ok(FlightLog {
        header,
        entries,
        ending,
    })
}

fn parse_entries(bytes: &[u8], mut at: usize) -> Result<(Vec<Entry>, Ending), ParseError> {
    let mut entries = Vec::new();
    loop {
        let start = at;
        let torn = Ending::Cut {
            torn_bytes: bytes.len() - start,
        };
        if start == bytes.len() {
            return Ok((entries, torn));
        }
        let Some(head) = bytes.get(at..at + HEAD_BYTES) else {
            return Ok((entries, torn));
        };
        at += HEAD_BYTES;
        // a kill tears the last record; a head the writer did not write, or a length no
        // record has, is damage
        let len = record_length([head[0], head[1], head[2], head[3]]).filter(|&l| l <= MAX_RECORD);
        let Some(len) = len else {
            return Err(ParseError::Damaged {
                what: format!("record {}", entries.len() + 1),
                offset: start,
            });
        };
        let Some(record) = bytes.get(at..at.saturating_add(len)) else {
            return Ok((entries, torn));
        };
        at += len;
        let Some(crc) = bytes.get(at..at + 4) else {
            return Ok((entries, torn));
        };
        at += 4;
        let damaged = || ParseError::Damaged {
            what: format!("record {}", entries.len() + 1),
            offset: start,
        };
        if crc32fast::hash(record).to_le_bytes() != crc {
            // a kill tears the last record only: one before others is damaged
            return if at == bytes.len() {
                Ok((entries, torn))
            } else {
                Err(damaged())
            };
        }
        if record == [END_TAG] {
            return Ok((entries, Ending::Closed));
        }
        // a whole record that does not decode is damage, not a kill
        let last_ns = entries.last().map_or(0, |e: &Entry| e.call.now_ns());
        entries.push(decode_entry(record, last_ns).ok_or_else(damaged)?);
    }
}

/// The files of a robot's state directory, by name, for a header; none when it has none yet.
pub fn state_files(dir: &Path) -> Result<StateFiles, FlightError> {
    let io = |action, path: &Path| {
        let path = path.to_path_buf();
        move |source| FlightError::Io {
            action,
            path,
            source,
        }
    };
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io("list", dir)(e)),
    };
    let mut files = Vec::new();
    for entry in entries {
        let entry = entry.map_err(io("list", dir))?;
        let path = entry.path();
        if !entry.file_type().map_err(io("look at", &path))?.is_file() {
            continue;
        }
        let bytes = std::fs::read(&path).map_err(io("read", &path))?;
        files.push((entry.file_name().to_string_lossy().into_owned(), bytes));
    }
    files.sort();
    Ok(files)
}

/// Writes `log` to a new file at `path`, as its process would have: a tool that edits a
/// record (a test that changes one input) writes it back with this.
pub fn write_flight(path: &Path, log: &FlightLog) -> Result<(), FlightError> {
    let mut w = FlightWriter::create(path, &log.header)?;
    for e in &log.entries {
        w.write(&e.call.map(Vec::as_slice), &e.outcome.map(Vec::as_slice));
    }
    match log.ending {
        Ending::Closed => w.close(),
        Ending::Cut { .. } => w.cut(),
    }
    w.take_error().map_or(Ok(()), Err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_head_reads_back_its_length_and_any_one_flipped_bit_is_found() {
        for len in [0usize, 1, 127, 128, 5_000, MAX_RECORD] {
            let mut out = Vec::new();
            assert!(put_record(&mut out, |o| o.resize(o.len() + len, 7)));
            let head: [u8; HEAD_BYTES] = [out[0], out[1], out[2], out[3]];
            assert_eq!(record_length(head), Some(len));
            for bit in 0..8 * HEAD_BYTES {
                let mut flipped = head;
                flipped[bit / 8] ^= 1 << (bit % 8);
                assert_eq!(record_length(flipped), None, "length {len}, bit {bit}");
            }
        }
    }

    #[test]
    fn a_call_time_reads_back_from_its_step_whichever_way_the_clock_went() {
        let times = [0, 1, 7, 1_000_000, u64::MAX, 3, u64::MAX / 2, 0, 42];
        let mut last = 0;
        for &now in &times {
            let step = time_step(now, last);
            assert_eq!(time_after(last, step), now, "from {last} to {now}");
            last = now;
        }
        assert!(
            time_step(1_500, 1_000) < 1 << 14,
            "a small step is a short varint"
        );
    }

    #[test]
    fn a_record_too_long_is_taken_back_whole() {
        let mut out = vec![9];
        assert!(!put_record(&mut out, |o| o.resize(o.len() + MAX_RECORD + 1, 1)));
        assert_eq!(out, [9]);
        assert!(put_record(&mut out, |o| o.push(END_TAG)));
        let mut at = 1;
        assert_eq!(take_varint(&out, &mut at), Some(1));
        assert_eq!(at, 1 + LENGTH_BYTES);
    }
}
