//! Replay: the member a flight record started from, built again, given every recorded call
//! in order; each answer is compared with the recorded one. Identical, or the first call,
//! tick and field that differ.

use formation::{MemberSet, RobotId};
use ipc_types::messages::{
    ActuationFrame, GroupBroadcast, Heartbeat, RelayFrame, RoundReport, SensorFrame, WireBytes,
};
use robot_mind::brain::Start;
use robot_mind::member::{Incarnation, Member};
use robot_mind::mind::RobotState;
use robot_mind::persist::{Journal, MemStore, PersistError, Store};
use swarm_config::{ConfigError, SwarmConfig};

use crate::log::{Call, Ending, Entry, FlightLog, Header, Outcome};
use crate::recorder::{handled, outcome_of};

/// Why a record could not be replayed at all.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// Its configuration does not load.
    #[error("the record's configuration does not load")]
    Config(#[from] ConfigError),
    /// Its robot id is not one.
    #[error("the record is of robot {0}, which no swarm has")]
    BadRobot(u16),
    /// Its kept memory could not be restored again.
    #[error("the record's kept memory does not restore")]
    Persist(#[from] PersistError),
    /// A recorded input is not a message of its kind.
    #[error("call {index}: the recorded {call} is {len} bytes, not one message")]
    NotAMessage {
        /// Which call (1 is the first).
        index: usize,
        /// Its kind.
        call: &'static str,
        /// Its length.
        len: usize,
    },
}

/// Where a replay first differed from its record.
#[derive(Debug, Clone, PartialEq)]
pub struct Divergence {
    /// Which call (1 is the first).
    pub index: usize,
    /// The call.
    pub call: &'static str,
    /// The tick of the latest sensor frame before it.
    pub tick: u64,
    /// When it was made (CLOCK_MONOTONIC ns).
    pub now_ns: u64,
    /// The first field that differs (`outcome` when the kinds of answer differ).
    pub field: String,
    /// What the record holds there.
    pub recorded: String,
    /// What the replay gave.
    pub replayed: String,
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "call {} ({}, tick {}): {} recorded {}, replayed {}",
            self.index, self.call, self.tick, self.field, self.recorded, self.replayed
        )
    }
}

/// What a replay found.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Every answer as recorded.
    Identical {
        /// Calls replayed.
        calls: usize,
        /// Ticks the robot sensed.
        frames: u64,
        /// The tick of the last sensor frame recorded.
        last_tick: u64,
        /// How the record ended.
        ending: Ending,
    },
    /// The first difference.
    Differs(Divergence),
}

/// The member `header` describes, as its process built it.
pub fn rebuild(header: &Header) -> Result<Member<MemStore>, ReplayError> {
    let config = SwarmConfig::from_toml(&header.config_toml, "the flight record's configuration")?;
    let id = RobotId::new(header.robot)
        .ok()
        .filter(|id| id.get() <= config.swarm.robots)
        .ok_or(ReplayError::BadRobot(header.robot))?;
    let (journal, state) = match &header.state {
        None => (None, RobotState::newborn()),
        Some(files) => {
            let mut store = MemStore::new();
            for (name, bytes) in files {
                store
                    .replace(name, bytes)
                    .map_err(|source| PersistError::Io {
                        action: "write",
                        path: store.path_of(name),
                        source,
                    })?;
            }
            let every = config.memory.compact_every as usize;
            let (journal, restored) = Journal::open_in(store, id, every)?;
            (Some(journal), RobotState::with_memory(restored.memory))
        }
    };
    let start = if header.rejoin {
        Start::Rejoin
    } else {
        Start::Fresh
    };
    let me = Incarnation {
        pid: header.pid,
        started_ns: header.started_ns,
    };
    let kept = (state, journal);
    Ok(Member::of_robot(
        &config,
        id,
        kept,
        start,
        header.mood_seed,
        me,
    ))
}

fn message<T: WireBytes>(bytes: &[u8], index: usize, call: &'static str) -> Result<T, ReplayError> {
    T::from_wire_prefix(bytes).ok_or(ReplayError::NotAMessage {
        index,
        call,
        len: bytes.len(),
    })
}

/// Makes one recorded call on `member`; what it gave back, or `Err` text when the member
/// failed where the recorded one went on.
fn call_again(
    member: &mut Member<MemStore>,
    entry: &Entry,
    index: usize,
) -> Result<Result<Outcome<Vec<u8>>, PersistError>, ReplayError> {
    let name = entry.call.name();
    Ok(match &entry.call {
        Call::Frame(i) => {
            let f: SensorFrame = message(&i.bytes, index, name)?;
            member
                .handle_frame(&f, i.from, i.now_ns)
                .map(|r| handled(&r))
        }
        Call::Relay(i) => {
            let f: RelayFrame = message(&i.bytes, index, name)?;
            member
                .handle_relay(&f, i.from, i.now_ns)
                .map(|r| handled(&r))
        }
        Call::Broadcast(i) => {
            let f: GroupBroadcast = message(&i.bytes, index, name)?;
            member
                .handle_broadcast(&f, i.from, i.now_ns)
                .map(|r| handled(&r))
        }
        Call::Heartbeat(i) => {
            let f: Heartbeat = message(&i.bytes, index, name)?;
            Ok(handled(&member.handle_heartbeat(&f, i.from, i.now_ns)))
        }
        Call::Listing { alive, now_ns } => member
            .handle_listing(*alive, *now_ns)
            .map(|()| Outcome::Taken),
        Call::Timeout { now_ns } => member.handle_timeout(*now_ns).map(|()| Outcome::Taken),
        Call::Leave { now_ns } => member.leave(*now_ns).map(|()| Outcome::Taken),
        Call::Poll { now_ns } => member
            .poll_transmit(*now_ns)
            .map(|t| outcome_of(t.as_ref()).map(|b| b.to_vec())),
    })
}

/// Replays `log`: identical, or where it first differs.
pub fn replay(log: &FlightLog) -> Result<Verdict, ReplayError> {
    let mut member = rebuild(&log.header)?;
    let mut tick = 0;
    for (i, entry) in log.entries.iter().enumerate() {
        let index = i + 1;
        if let Call::Frame(input) = &entry.call
            && let Some(f) = SensorFrame::from_wire_prefix(&input.bytes)
        {
            tick = f.tick;
        }
        let differs = |field: String, recorded: String, replayed: String| Divergence {
            index,
            call: entry.call.name(),
            tick,
            now_ns: entry.call.now_ns(),
            field,
            recorded,
            replayed,
        };
        match call_again(&mut member, entry, index)? {
            Err(e) => {
                let failed = format!("a failure to keep its memory: {e}");
                let d = differs("outcome".into(), "a call that went on".into(), failed);
                return Ok(Verdict::Differs(d));
            }
            Ok(got) if got == entry.outcome => {}
            Ok(got) => {
                let (field, recorded, replayed) = first_difference(&entry.outcome, &got);
                return Ok(Verdict::Differs(differs(field, recorded, replayed)));
            }
        }
    }
    // a closed record was drained to its end: anything left would never have been published
    if log.ending == Ending::Closed && member.transmit_pending() {
        return Ok(Verdict::Differs(Divergence {
            index: log.entries.len(),
            call: "end of record",
            tick,
            now_ns: log.entries.last().map_or(0, |e| e.call.now_ns()),
            field: "outbox".into(),
            recorded: "empty".into(),
            replayed: "a frame still to publish".into(),
        }));
    }
    Ok(Verdict::Identical {
        calls: log.entries.len(),
        frames: member.frames(),
        last_tick: tick,
        ending: log.ending,
    })
}

/// The outcome's kind, and its message pretty-printed field by field.
fn described(outcome: &Outcome<Vec<u8>>) -> (String, Option<String>) {
    fn pretty<T: WireBytes + std::fmt::Debug>(bytes: &[u8]) -> Option<String> {
        T::from_wire_prefix(bytes).map(|m| format!("{m:#?}"))
    }
    match outcome {
        Outcome::Taken => ("taken".into(), None),
        Outcome::Dropped(k) => (format!("dropped ({k})"), None),
        Outcome::Nothing => ("nothing to publish".into(), None),
        Outcome::Relay {
            to,
            starts_round,
            bytes,
        } => (
            format!("a relay to robot {to} (starts a round: {starts_round})"),
            pretty::<RelayFrame>(bytes),
        ),
        Outcome::Broadcast { tell, bytes } => (
            format!("a broadcast telling {}", robots_named(*tell)),
            pretty::<GroupBroadcast>(bytes),
        ),
        Outcome::Actuation(b) => ("an actuation".into(), pretty::<ActuationFrame>(b)),
        Outcome::Heartbeat(b) => ("a heartbeat".into(), pretty::<Heartbeat>(b)),
        Outcome::Report(b) => ("a round report".into(), pretty::<RoundReport>(b)),
    }
}

/// The robots of `set` by number, as "robots 1, 3, 5".
fn robots_named(set: MemberSet) -> String {
    let ids: Vec<String> = set.iter().map(|r| r.get().to_string()).collect();
    format!("robots {}", ids.join(", "))
}

/// The first field where two outcomes differ: `(field, recorded, replayed)`.
fn first_difference(
    recorded: &Outcome<Vec<u8>>,
    replayed: &Outcome<Vec<u8>>,
) -> (String, String, String) {
    let (kind_r, msg_r) = described(recorded);
    let (kind_p, msg_p) = described(replayed);
    if kind_r != kind_p {
        return ("outcome".into(), kind_r, kind_p);
    }
    let (Some(a), Some(b)) = (msg_r, msg_p) else {
        return ("outcome".into(), kind_r, kind_p);
    };
    let lines_a: Vec<&str> = a.lines().collect();
    let lines_b: Vec<&str> = b.lines().collect();
    let Some(at) =
        (0..lines_a.len().max(lines_b.len())).find(|&i| lines_a.get(i) != lines_b.get(i))
    else {
        return ("outcome".into(), kind_r, kind_p);
    };
    let field_of = |line: Option<&&str>| {
        let line = line.map_or("", |l| l.trim().trim_end_matches(','));
        match line.split_once(": ") {
            Some((name, value)) => (name.to_string(), value.to_string()),
            None => (String::new(), line.to_string()),
        }
    };
    let (name, value_r) = field_of(lines_a.get(at));
    let (_, value_p) = field_of(lines_b.get(at));
    let path = enclosing(&lines_a, at)
        .into_iter()
        .chain([name])
        .filter(|s| !s.is_empty());
    let field = format!("{kind_r}: {}", path.collect::<Vec<_>>().join("."));
    (field, value_r, value_p)
}

/// The names of the fields that hold line `at` of a pretty-printed message, outermost first.
fn enclosing(lines: &[&str], at: usize) -> Vec<String> {
    let indent = |l: &str| l.len() - l.trim_start().len();
    let mut depth = lines.get(at).map_or(0, |l| indent(l));
    let mut names = Vec::new();
    for line in lines[..at.min(lines.len())].iter().rev() {
        if indent(line) < depth && (line.ends_with('{') || line.ends_with('[')) {
            depth = indent(line);
            if let Some((name, _)) = line.trim().split_once(": ") {
                names.push(name.to_string());
            }
        }
    }
    names.reverse();
    names
}
