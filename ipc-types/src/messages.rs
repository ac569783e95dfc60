//! The messages of a swarm, as laid out in shared memory.
//!
//! Every message is `#[repr(C)]` with an explicit type name (so that processes built from
//! different module paths still agree) and starts with [`PROTOCOL_VERSION`]. Fixed-size arrays
//! with a count stand in for lists; an id or call number of 0 means "none".
//!
//! Every byte of a message is a field: the fields are laid out by alignment and what would be
//! padding is an explicit `_reserved` array, so that a sample holds only bytes its sender
//! meant to write (a struct's padding is whatever was in the sender's memory, and every reader
//! of the shared memory sees it). Each layout is checked at compile time to have no padding.
//! Flags are `u8` (0 or 1), never `bool` or an enum: a byte written by a process this code
//! did not build cannot make an invalid value of a Rust type.

#[cfg(feature = "shm")]
use iceoryx2::prelude::ZeroCopySend;

/// Version of the wire protocol; a message of another version is dropped and counted.
pub const PROTOCOL_VERSION: u16 = 2;

/// Largest swarm the runtime is built for: the messages describe it, the services are sized for
/// it, and the configuration refuses more.
pub const MAX_ROBOTS: u16 = 256;

/// Length of every per-robot array of a message: [`MAX_ROBOTS`] entries.
pub const ROBOT_SLOTS: usize = MAX_ROBOTS as usize;

/// Largest number of neighbours one sensor frame reports (the nearest ones).
pub const MAX_NEIGHBOURS: usize = 16;

/// Defines a wire message and checks at compile time that its fields fill it: that it has no
/// padding, whose bytes nobody writes.
macro_rules! wire_message {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $(#[$fmeta:meta])* pub $field:ident : $fty:ty, )*
        }
    ) => {
        $(#[$meta])*
        #[repr(C)]
        pub struct $name {
            $( $(#[$fmeta])* pub $field: $fty, )*
        }

        const _: () = assert!(
            core::mem::size_of::<$name>() == 0 $( + core::mem::size_of::<$fty>() )*,
            concat!(stringify!($name), " has padding: make it an explicit `_reserved` field")
        );

        impl sealed::PlainBytes for $name {}
        impl WireBytes for $name {}
    };
}

mod sealed {
    /// Only the wire messages, whose layouts are checked to have no padding and whose fields
    /// are all integers and floats, are plain bytes.
    pub trait PlainBytes: Copy + 'static {}
}

/// A message as the bytes of its layout, to carry it where shared memory does not reach (to
/// another host). Every field of a wire message is an integer or a float, or an array of them,
/// and no byte is padding: so every message has its bytes, and every run of bytes of the
/// right length is a message (whose values are checked where it is used, as any sample's).
pub trait WireBytes: sealed::PlainBytes {
    /// The message's bytes, in this machine's byte order.
    fn as_wire_bytes(&self) -> &[u8] {
        // SAFETY: `Self` has no padding (checked where it is defined), so each of its
        // `size_of::<Self>()` bytes is initialized, and the slice borrows `self`
        #[allow(unsafe_code)]
        unsafe {
            core::slice::from_raw_parts((self as *const Self).cast::<u8>(), size_of::<Self>())
        }
    }

    /// The message whose bytes start with `bytes`, the rest zero; `None` when they are
    /// longer than one message. What [`InUse::wire_bytes_in_use`] kept reads back this way.
    fn from_wire_prefix(bytes: &[u8]) -> Option<Self> {
        if bytes.len() > size_of::<Self>() {
            return None;
        }
        // no buffer of the message's size per call: replay reads every recorded message so
        let mut whole = core::mem::MaybeUninit::<Self>::zeroed();
        // SAFETY: `bytes` fits the message, the copy is bytewise, and every bit pattern (the
        // zeros included) is a value of every field (integers and floats only)
        #[allow(unsafe_code)]
        unsafe {
            core::ptr::copy_nonoverlapping(
                bytes.as_ptr(),
                whole.as_mut_ptr().cast::<u8>(),
                bytes.len(),
            );
            Some(whole.assume_init())
        }
    }

    /// The message of `bytes`, or `None` when they are not exactly one message long.
    fn from_wire_bytes(bytes: &[u8]) -> Option<Self> {
        if bytes.len() != size_of::<Self>() {
            return None;
        }
        // SAFETY: the length matches, the read is unaligned, and every bit pattern is a value
        // of every field (integers and floats only)
        #[allow(unsafe_code)]
        Some(unsafe { core::ptr::read_unaligned(bytes.as_ptr().cast::<Self>()) })
    }
}

/// A message with arrays whose entries past their count no receiver reads: its bytes up to
/// the last entry in use are all that can matter to what a receiver does.
pub trait InUse: WireBytes {
    /// The length of the bytes that can matter.
    fn used_len(&self) -> usize;

    /// The bytes that can matter: a recording keeps these, and reads them back with
    /// [`WireBytes::from_wire_prefix`].
    fn wire_bytes_in_use(&self) -> &[u8] {
        &self.as_wire_bytes()[..self.used_len().min(size_of::<Self>())]
    }
}

impl InUse for SensorFrame {
    fn used_len(&self) -> usize {
        let used = usize::from(self.neighbour_count).min(MAX_NEIGHBOURS);
        core::mem::offset_of!(SensorFrame, neighbours) + used * size_of::<NeighbourEntry>()
    }
}

impl InUse for RelayFrame {
    fn used_len(&self) -> usize {
        let used = usize::from(self.count).min(ROBOT_SLOTS);
        core::mem::offset_of!(RelayFrame, contributions) + used * size_of::<ContributionEntry>()
    }
}

impl InUse for GroupBroadcast {
    fn used_len(&self) -> usize {
        // the roster and succession stand before the contributions, whole
        let used = usize::from(self.count).min(ROBOT_SLOTS);
        core::mem::offset_of!(GroupBroadcast, contributions) + used * size_of::<ContributionEntry>()
    }
}

/// A wire flag: 1 for true, 0 for false.
pub fn flag(value: bool) -> u8 {
    u8::from(value)
}

/// A wire flag read back: anything but 0 is true.
pub fn is_set(flag: u8) -> bool {
    flag != 0
}

wire_message! {
    /// One robot within proximity range.
    #[derive(Debug, Clone, Copy, PartialEq, Default)]
    #[cfg_attr(feature = "shm", derive(ZeroCopySend), type_name("cirba.NeighbourEntry.2"))]
    pub struct NeighbourEntry {
        /// Its position minus the receiver's, x (world frame).
        pub dx: f64,
        /// Its position minus the receiver's, y (world frame).
        pub dy: f64,
        /// Its heading.
        pub theta: f64,
        /// Its id.
        pub robot_id: u16,
        /// Zero.
        pub _reserved: [u8; 6],
    }
}

wire_message! {
    /// `world/sensors/<id>`: what robot `id` senses on one tick.
    #[derive(Debug, Clone, Copy, PartialEq, Default)]
    #[cfg_attr(feature = "shm", derive(ZeroCopySend), type_name("cirba.SensorFrame.2"))]
    pub struct SensorFrame {
        /// [`PROTOCOL_VERSION`].
        pub protocol: u16,
        /// The robot it is for.
        pub robot_id: u16,
        /// Entries of `neighbours` in use.
        pub neighbour_count: u16,
        /// Contact during the last tick (flag).
        pub bump: u8,
        /// Whether the light fed it during the last tick (flag).
        pub fed_by_light: u8,
        /// The open home call, 0 if none.
        pub call: u32,
        /// The call whose outcome this frame reports, 0 if none.
        pub outcome_call: u32,
        /// Whether that outcome was a meal (flag).
        pub outcome_fed: u8,
        /// Zero.
        pub _reserved: [u8; 7],
        /// Tick number.
        pub tick: u64,
        /// Simulated time, seconds.
        pub sim_time: f64,
        /// Odometry: position, x.
        pub x: f64,
        /// Odometry: position, y.
        pub y: f64,
        /// Odometry: heading.
        pub theta: f64,
        /// Turn rate.
        pub omega: f64,
        /// Left eye.
        pub light_left: f64,
        /// Right eye.
        pub light_right: f64,
        /// Energy.
        pub energy: f64,
        /// CLOCK_MONOTONIC when the world sent it, nanoseconds.
        pub sent_ns: u64,
        /// Robots in range, nearest first.
        pub neighbours: [NeighbourEntry; MAX_NEIGHBOURS],
    }
}

/// A robot's role in its epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum Role {
    /// On its own: no group round has reached it.
    #[default]
    Solo = 0,
    /// A follower of the formation.
    Follower = 1,
    /// The lead, which computes and broadcasts the group's gains and decisions.
    Pivot = 2,
}

impl Role {
    /// The role encoded as `value`, if it is one.
    pub fn from_u8(value: u8) -> Option<Role> {
        match value {
            0 => Some(Role::Solo),
            1 => Some(Role::Follower),
            2 => Some(Role::Pivot),
            _ => None,
        }
    }
}

wire_message! {
    /// `robot/<id>/actuation`: a robot's command for one tick, and what it decided (for the
    /// world's recording).
    #[derive(Debug, Clone, Copy, PartialEq, Default)]
    #[cfg_attr(feature = "shm", derive(ZeroCopySend), type_name("cirba.ActuationFrame.2"))]
    pub struct ActuationFrame {
        /// [`PROTOCOL_VERSION`].
        pub protocol: u16,
        /// Who sends it.
        pub robot_id: u16,
        /// What it was doing (robot-proc's `Activity` as a number).
        pub activity: u8,
        /// Its [`Role`] as a number.
        pub role: u8,
        /// Whether it was hungry (flag).
        pub hungry: u8,
        /// Whether `p_sl` holds a decision taken this tick (flag).
        pub has_p_sl: u8,
        /// Whether `p_rsp` holds a decision taken this tick (flag).
        pub has_p_rsp: u8,
        /// Whether the group's latest verdict sent the formation home (flag).
        pub group_respond: u8,
        /// Zero.
        pub _reserved: [u8; 6],
        /// The call it answers by coming home, 0 if none.
        pub answering_call: u32,
        /// Its place (grid cell), column.
        pub place_ix: i32,
        /// Its place, row.
        pub place_iy: i32,
        /// Its visits to that place so far.
        pub place_visits: u32,
        /// Changes of conceptual memory made this tick.
        pub learned: u32,
        /// The call of the group's latest verdict, 0 if none.
        pub group_call: u32,
        /// The tick answered.
        pub tick: u64,
        /// Its epoch (packed), 0 when solo.
        pub epoch: u64,
        /// The last decision round it applied.
        pub round: u64,
        /// Torque `F`.
        pub torque: f64,
        /// Forward speed.
        pub speed: f64,
        /// `kp` the controller used.
        pub kp: f64,
        /// `kd` the controller used.
        pub kd: f64,
        /// Its own gains at its place: `kp`.
        pub own_kp: f64,
        /// Its own gains at its place: `kd`.
        pub own_kd: f64,
        /// `P_exp_light`.
        pub p_exp_light: f64,
        /// `P_exp_call`.
        pub p_exp_call: f64,
        /// `P_sl` of a light-search decision this tick.
        pub p_sl: f64,
        /// `P_rsp` of a home-call decision this tick.
        pub p_rsp: f64,
        /// The group's `P_rsp` (eq. 13) of its latest verdict.
        pub group_p_rsp: f64,
        /// CLOCK_MONOTONIC when sent, nanoseconds.
        pub sent_ns: u64,
    }
}

/// A robot's liveness status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum Status {
    /// Ports open, not yet in a roster.
    #[default]
    Joining = 0,
    /// A member of the roster of its epoch.
    Member = 1,
    /// Shutting down.
    Leaving = 2,
}

impl Status {
    /// The status encoded as `value`, if it is one.
    pub fn from_u8(value: u8) -> Option<Status> {
        match value {
            0 => Some(Status::Joining),
            1 => Some(Status::Member),
            2 => Some(Status::Leaving),
            _ => None,
        }
    }
}

wire_message! {
    /// `group/heartbeat`: a robot is alive, what light it sees and which epoch it is in.
    #[derive(Debug, Clone, Copy, PartialEq, Default)]
    #[cfg_attr(feature = "shm", derive(ZeroCopySend), type_name("cirba.Heartbeat.2"))]
    pub struct Heartbeat {
        /// [`PROTOCOL_VERSION`].
        pub protocol: u16,
        /// Who is alive.
        pub robot_id: u16,
        /// Its [`Status`] as a number.
        pub status: u8,
        /// Zero.
        pub _reserved: [u8; 3],
        /// Its process id.
        pub pid: u32,
        /// Group messages it dropped so far (unverified senders, values out of bounds, old
        /// epochs).
        pub dropped: u32,
        /// Increases with every heartbeat of this process.
        pub seq: u64,
        /// CLOCK_MONOTONIC when the process started, nanoseconds (tells restarts apart).
        pub incarnation: u64,
        /// Its epoch (packed); while it waits to join, the highest epoch it has heard of; 0
        /// when none.
        pub epoch: u64,
        /// The last tick it answered.
        pub tick: u64,
        /// Its light reading.
        pub light: f64,
        /// The last change of conceptual memory it journaled (0: none, or no journal).
        pub learned_seq: u64,
        /// A digest of its conceptual memory (FNV-1a of its encoding).
        pub memory_digest: u64,
        /// CLOCK_MONOTONIC when sent, nanoseconds.
        pub sent_ns: u64,
    }
}

wire_message! {
    /// One robot's contribution to a decision round, as it travels the relay.
    #[derive(Debug, Clone, Copy, PartialEq, Default)]
    #[cfg_attr(feature = "shm", derive(ZeroCopySend), type_name("cirba.ContributionEntry.2"))]
    pub struct ContributionEntry {
        /// `kp_i` at its place.
        pub kp: f64,
        /// `kd_i` at its place.
        pub kd: f64,
        /// Its fresh mood `m_i`.
        pub mood: f64,
        /// `p_exp_call_i * dL`.
        pub p_exp_call_dl: f64,
        /// Its light reading.
        pub light: f64,
        /// A follower's distance from its slot, 0 for the pivot.
        pub slot_error: f64,
        /// CLOCK_MONOTONIC when it added its contribution (this hop's stamp), nanoseconds.
        pub stamp_ns: u64,
        /// Who contributed.
        pub robot_id: u16,
        /// Whether it is hungry (flag).
        pub hungry: u8,
        /// Zero.
        pub _reserved: [u8; 5],
    }
}

wire_message! {
    /// `group/relay/<id>`: the contributions of a round so far, from robot `id`'s predecessor.
    #[derive(Debug, Clone, Copy, PartialEq)]
    #[cfg_attr(feature = "shm", derive(ZeroCopySend), type_name("cirba.RelayFrame.3"))]
    pub struct RelayFrame {
        /// [`PROTOCOL_VERSION`].
        pub protocol: u16,
        /// The sender.
        pub from: u16,
        /// The receiver.
        pub to: u16,
        /// Entries of `contributions` in use.
        pub count: u16,
        /// The epoch (packed).
        pub epoch: u64,
        /// The round number.
        pub round: u64,
        /// The control tick the round belongs to.
        pub tick: u64,
        /// The contributions, in the order the hops added them.
        pub contributions: [ContributionEntry; ROBOT_SLOTS],
    }
}

impl Default for RelayFrame {
    fn default() -> Self {
        Self {
            protocol: PROTOCOL_VERSION,
            from: 0,
            to: 0,
            count: 0,
            epoch: 0,
            round: 0,
            tick: 0,
            contributions: [ContributionEntry::default(); ROBOT_SLOTS],
        }
    }
}

/// The group's answer to a home call, as broadcast.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum CallDecision {
    /// No call was decided this round.
    #[default]
    None = 0,
    /// The formation returns home for `call`.
    Respond = 1,
    /// The formation keeps searching.
    Decline = 2,
}

impl CallDecision {
    /// The decision encoded as `value`, if it is one.
    pub fn from_u8(value: u8) -> Option<CallDecision> {
        match value {
            0 => Some(CallDecision::None),
            1 => Some(CallDecision::Respond),
            2 => Some(CallDecision::Decline),
            _ => None,
        }
    }
}

wire_message! {
    /// `group/broadcast`: the pivot's result of a round, to every member.
    #[derive(Debug, Clone, Copy, PartialEq)]
    #[cfg_attr(feature = "shm", derive(ZeroCopySend), type_name("cirba.GroupBroadcast.3"))]
    pub struct GroupBroadcast {
        /// [`PROTOCOL_VERSION`].
        pub protocol: u16,
        /// The pivot (sender).
        pub pivot: u16,
        /// The lead from now on: the pivot of `next_epoch`.
        pub lead: u16,
        /// Entries of `roster` in use.
        pub roster_len: u16,
        /// Entries of `contributions` in use.
        pub count: u16,
        /// Entries of `succession` in use.
        pub succession_len: u16,
        /// What it announces: 0 a round's result, 1 a change of roster between rounds.
        pub kind: u8,
        /// [`CallDecision`] of this round as a number.
        pub decision: u8,
        /// Zero.
        pub _reserved: [u8; 2],
        /// The call decided this round, 0 if none.
        pub call: u32,
        /// The last call the group has decided on, 0 if none.
        pub decided_call: u32,
        /// The epoch the round ran in (packed).
        pub epoch: u64,
        /// The epoch from now on (packed): a new one when the lead or the roster changed.
        pub next_epoch: u64,
        /// The round number.
        pub round: u64,
        /// The control tick the round belongs to.
        pub tick: u64,
        /// Group gain `kp_g` (eq. 14).
        pub kp_g: f64,
        /// Group gain `kd_g` (eq. 14).
        pub kd_g: f64,
        /// Group `P_rsp` (eq. 13) when a call was decided.
        pub p_rsp: f64,
        /// The lead's pose by its own odometry, x.
        pub lead_x: f64,
        /// The lead's pose, y.
        pub lead_y: f64,
        /// The lead's heading.
        pub lead_theta: f64,
        /// The lead's commanded speed.
        pub lead_speed: f64,
        /// The lead's turn rate.
        pub lead_omega: f64,
        /// The worst slot error a follower reported.
        pub worst_slot_error: f64,
        /// CLOCK_MONOTONIC when the pivot sent it, nanoseconds.
        pub sent_ns: u64,
        /// The roster from now on, in relay order, pivot last.
        pub roster: [u16; ROBOT_SLOTS],
        /// Who takes over if the pivot fails, most light first.
        pub succession: [u16; ROBOT_SLOTS],
        /// Every hop's contribution, with its stamp.
        pub contributions: [ContributionEntry; ROBOT_SLOTS],
    }
}

impl Default for GroupBroadcast {
    fn default() -> Self {
        Self {
            protocol: PROTOCOL_VERSION,
            pivot: 0,
            lead: 0,
            roster_len: 0,
            count: 0,
            succession_len: 0,
            kind: 0,
            decision: 0,
            _reserved: [0; 2],
            call: 0,
            decided_call: 0,
            epoch: 0,
            next_epoch: 0,
            round: 0,
            tick: 0,
            kp_g: 0.0,
            kd_g: 0.0,
            p_rsp: 0.0,
            lead_x: 0.0,
            lead_y: 0.0,
            lead_theta: 0.0,
            lead_speed: 0.0,
            lead_omega: 0.0,
            worst_slot_error: 0.0,
            sent_ns: 0,
            roster: [0; ROBOT_SLOTS],
            succession: [0; ROBOT_SLOTS],
            contributions: [ContributionEntry::default(); ROBOT_SLOTS],
        }
    }
}

impl GroupBroadcast {
    /// The entries of `roster` in use: the members from now on, in relay order, pivot last.
    pub fn roster_in_use(&self) -> &[u16] {
        &self.roster[..usize::from(self.roster_len).min(self.roster.len())]
    }
}

wire_message! {
    /// `world/status`: the world's progress, for observers such as the launcher.
    #[derive(Debug, Clone, Copy, PartialEq, Default)]
    #[cfg_attr(feature = "shm", derive(ZeroCopySend), type_name("cirba.WorldStatus.4"))]
    pub struct WorldStatus {
        /// [`PROTOCOL_VERSION`].
        pub protocol: u16,
        /// Robots taking part in the current tick.
        pub robots_present: u16,
        /// 0 once the world has stopped (flag).
        pub running: u8,
        /// Zero.
        pub _reserved: [u8; 3],
        /// The current tick.
        pub tick: u64,
        /// Simulated time, seconds.
        pub sim_time: f64,
        /// Simulated seconds the run lasts, 0 for "until stopped".
        pub duration: f64,
        /// CLOCK_MONOTONIC when sent, nanoseconds.
        pub sent_ns: u64,
        /// Real-time ticks that started late so far (0 in lockstep).
        pub late_ticks: u64,
        /// Ticks so far whose every asked robot answered.
        pub answered_ticks: u64,
        /// Over those ticks, the median time from the world's first frame of the tick to its
        /// last answer (sense to act: taken in lockstep, published in real time),
        /// nanoseconds; refreshed every tenth of a second.
        pub sense_to_act_p50_ns: u64,
        /// The same, 99th percentile.
        pub sense_to_act_p99_ns: u64,
    }
}

wire_message! {
    /// `group/stats`: one member's account of one decision round, for observers (the profiler).
    #[derive(Debug, Clone, Copy, PartialEq, Default)]
    #[cfg_attr(feature = "shm", derive(ZeroCopySend), type_name("cirba.RoundReport.2"))]
    pub struct RoundReport {
        /// [`PROTOCOL_VERSION`].
        pub protocol: u16,
        /// The member reporting.
        pub robot_id: u16,
        /// Members that contributed to the round.
        pub hops: u16,
        /// Its place in the relay, from 0 (the pivot's is `hops - 1`; `u16::MAX` when it did
        /// not contribute).
        pub position: u16,
        /// Members of the roster the round ran over: each reports it once.
        pub members: u16,
        /// Its [`Role`] in the round, as a number.
        pub role: u8,
        /// Zero.
        pub _reserved: [u8; 5],
        /// The epoch of the round (packed).
        pub epoch: u64,
        /// The round number.
        pub round: u64,
        /// Its control tick.
        pub tick: u64,
        /// CLOCK_MONOTONIC of the first contribution's send (the round's start), nanoseconds.
        pub first_ns: u64,
        /// CLOCK_MONOTONIC of the pivot's broadcast.
        pub broadcast_ns: u64,
        /// CLOCK_MONOTONIC of this member's receipt of the broadcast.
        pub received_ns: u64,
        /// CLOCK_MONOTONIC of its own hop: when it sent its relay frame (the pivot: when it
        /// folded its contribution, just before the broadcast).
        pub sent_ns: u64,
        /// CLOCK_MONOTONIC of its receipt of the sensor frame of the round's tick (0: unknown).
        pub frame_ns: u64,
    }
}

/// Longest text a note carries.
pub const NOTE_LEN: usize = 120;

wire_message! {
    /// `world/notes`: something done to the swarm from outside (a fault injected, a robot
    /// restarted), for the world to write into its recording at the tick it learns of it.
    #[derive(Debug, Clone, Copy, PartialEq)]
    #[cfg_attr(feature = "shm", derive(ZeroCopySend), type_name("cirba.Note.2"))]
    pub struct Note {
        /// [`PROTOCOL_VERSION`].
        pub protocol: u16,
        /// Bytes of `text` in use.
        pub len: u16,
        /// Zero.
        pub _reserved: [u8; 4],
        /// CLOCK_MONOTONIC when it happened, nanoseconds.
        pub at_ns: u64,
        /// What happened, UTF-8.
        pub text: [u8; NOTE_LEN],
    }
}

impl Note {
    /// A note saying `text` (cut to [`NOTE_LEN`] bytes at a character boundary).
    pub fn new(text: &str, at_ns: u64) -> Self {
        let mut end = text.len().min(NOTE_LEN);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        let mut buf = [0u8; NOTE_LEN];
        buf[..end].copy_from_slice(&text.as_bytes()[..end]);
        Self {
            protocol: PROTOCOL_VERSION,
            len: end as u16,
            _reserved: [0; 4],
            at_ns,
            text: buf,
        }
    }

    /// The text.
    pub fn text(&self) -> String {
        let len = usize::from(self.len).min(NOTE_LEN);
        String::from_utf8_lossy(&self.text[..len]).into_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `(name, size, alignment)` of every wire message.
    fn wire_messages() -> Vec<(&'static str, usize, usize)> {
        macro_rules! of {
            ($($t:ty),*) => { vec![$((stringify!($t), size_of::<$t>(), align_of::<$t>())),*] };
        }
        of!(
            NeighbourEntry,
            SensorFrame,
            ActuationFrame,
            Heartbeat,
            ContributionEntry,
            RelayFrame,
            GroupBroadcast,
            WorldStatus,
            RoundReport,
            Note
        )
    }

    #[test]
    fn the_outside_clients_page_gives_every_messages_true_size_type_name_and_layout() {
        let page = include_str!("../../docs/CLIENTS.md");
        let source = include_str!("messages.rs");
        for (name, size, align) in wire_messages() {
            let row = page
                .lines()
                .find(|l| l.starts_with(&format!("| `{name}` |")))
                .unwrap_or_else(|| panic!("docs/CLIENTS.md has no row for {name}"));
            let cells: Vec<&str> = row.split('|').map(str::trim).collect();
            let type_name = cells[2].trim_matches('`');
            assert_eq!(cells[3], size.to_string(), "{name}'s size");
            assert_eq!(cells[4], align.to_string(), "{name}'s alignment");
            assert!(
                source.contains(&format!("type_name(\"{type_name}\")")),
                "{name}'s type name {type_name}"
            );
            // the layout's last field ends where the message does
            let layout = page
                .split(&format!("### {name}\n"))
                .nth(1)
                .unwrap_or_else(|| panic!("docs/CLIENTS.md has no layout of {name}"));
            let offsets: Vec<usize> = layout
                .lines()
                .skip(3)
                .take_while(|l| l.starts_with("| "))
                .filter_map(|l| l.split('|').nth(1)?.trim().parse().ok())
                .collect();
            assert!(offsets.windows(2).all(|w| w[0] < w[1]), "{name}'s offsets");
            assert!(
                offsets.last().is_some_and(|&o| o < size),
                "{name}'s last offset"
            );
        }
    }

    #[test]
    fn the_bytes_in_use_read_back_as_the_message() {
        let mut relay = RelayFrame {
            count: 2,
            ..RelayFrame::default()
        };
        relay.contributions[1].kp = 2.5;
        let kept = relay.wire_bytes_in_use();
        assert_eq!(kept.len(), 32 + 2 * 64);
        assert_eq!(RelayFrame::from_wire_prefix(kept), Some(relay));
        relay.count = 999;
        assert_eq!(relay.wire_bytes_in_use().len(), size_of::<RelayFrame>());
        let frame = SensorFrame {
            neighbour_count: 40,
            ..SensorFrame::default()
        };
        assert_eq!(frame.wire_bytes_in_use().len(), size_of::<SensorFrame>());
        assert!(SensorFrame::from_wire_prefix(&[0; 700]).is_none());
    }

    #[test]
    fn notes_keep_their_text_and_cut_long_ones_at_a_character() {
        assert_eq!(
            Note::new("kill robot-2 at 12.5 s", 1).text(),
            "kill robot-2 at 12.5 s"
        );
        let long = "é".repeat(100);
        let n = Note::new(&long, 1);
        assert!(n.text().len() <= NOTE_LEN && n.text().chars().all(|c| c == 'é'));
    }

    #[test]
    fn flags_are_one_byte_each_way() {
        assert_eq!((flag(true), flag(false)), (1, 0));
        assert!(is_set(1) && is_set(0xff) && !is_set(0));
    }

    #[test]
    fn every_message_starts_with_its_protocol_version() {
        // outside clients tell versions apart by the first two bytes of any sample
        assert_eq!(core::mem::offset_of!(SensorFrame, protocol), 0);
        assert_eq!(core::mem::offset_of!(ActuationFrame, protocol), 0);
        assert_eq!(core::mem::offset_of!(Heartbeat, protocol), 0);
        assert_eq!(core::mem::offset_of!(RelayFrame, protocol), 0);
        assert_eq!(core::mem::offset_of!(GroupBroadcast, protocol), 0);
        assert_eq!(core::mem::offset_of!(WorldStatus, protocol), 0);
        assert_eq!(core::mem::offset_of!(RoundReport, protocol), 0);
        assert_eq!(core::mem::offset_of!(Note, protocol), 0);
    }

    #[test]
    fn a_message_crosses_as_its_bytes_and_only_whole_ones_come_back() {
        let mut frame = SensorFrame {
            robot_id: 3,
            tick: 77,
            x: -1.25,
            neighbour_count: 1,
            ..SensorFrame::default()
        };
        frame.neighbours[0].robot_id = 2;
        let bytes = frame.as_wire_bytes().to_vec();
        assert_eq!(bytes.len(), size_of::<SensorFrame>());
        assert_eq!(SensorFrame::from_wire_bytes(&bytes), Some(frame));
        assert_eq!(SensorFrame::from_wire_bytes(&bytes[1..]), None, "short");
        assert_eq!(
            SensorFrame::from_wire_bytes(&[bytes.clone(), vec![0]].concat()),
            None
        );
        // any bytes of the right length are a message; its values are checked where used
        let noise = vec![0xa5; size_of::<Heartbeat>()];
        let hb = Heartbeat::from_wire_bytes(&noise).expect("a heartbeat's length");
        assert_eq!(hb.robot_id, 0xa5a5);
    }
}
