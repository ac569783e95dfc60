//! A member whose every call is written down: the robot process drives this instead of the
//! bare [`Member`], and the record it leaves is what [`crate::replay()`] checks.
//!
//! A frame's arrays are kept up to their counts ([`InUse`]): no member reads past them, and
//! the rest of a relay or a broadcast is kilobytes the robot would otherwise touch (cold, in
//! shared memory) on every hop.

use std::borrow::Cow;

use formation::MemberSet;
use ipc_types::Origin;
use ipc_types::messages::{GroupBroadcast, Heartbeat, InUse, RelayFrame, SensorFrame, WireBytes};
use robot_mind::brain::Rejected;
use robot_mind::member::{Member, Transmit};
use robot_mind::persist::{PersistError, Store};

use crate::log::{Call, FlightError, FlightWriter, Input, Outcome};

/// A member and, when it is recorded, its flight file.
#[derive(Debug)]
pub struct RecordedMember<S: Store> {
    member: Member<S>,
    flight: Option<FlightWriter>,
}

/// What a handled message gave back, as recorded.
pub(crate) fn handled<B>(result: &Option<Rejected>) -> Outcome<B> {
    match result {
        None => Outcome::Taken,
        Some(why) => Outcome::Dropped(Cow::Borrowed(why.kind())),
    }
}

/// What a poll gave back, as recorded: the frame as the member made it, before the process
/// stamps it with the time it leaves.
pub fn outcome_of(transmit: Option<&Transmit>) -> Outcome<&[u8]> {
    match transmit {
        None => Outcome::Nothing,
        Some(Transmit::Relay {
            to,
            starts_round,
            frame,
        }) => Outcome::Relay {
            to: to.get(),
            starts_round: *starts_round,
            bytes: frame.wire_bytes_in_use(),
        },
        Some(Transmit::Broadcast { frame, tell }) => Outcome::Broadcast {
            tell: *tell,
            bytes: frame.wire_bytes_in_use(),
        },
        Some(Transmit::Actuation(f)) => Outcome::Actuation(f.as_wire_bytes()),
        Some(Transmit::Heartbeat(f)) => Outcome::Heartbeat(f.as_wire_bytes()),
        Some(Transmit::Report(f)) => Outcome::Report(f.as_wire_bytes()),
    }
}

impl<S: Store> RecordedMember<S> {
    /// `member`, recorded into `flight` if given.
    pub fn new(member: Member<S>, flight: Option<FlightWriter>) -> Self {
        Self { member, flight }
    }

    /// The member.
    pub fn member(&self) -> &Member<S> {
        &self.member
    }

    fn record(&mut self, call: Call<&[u8]>, outcome: &Outcome<&[u8]>) {
        if let Some(f) = self.flight.as_mut() {
            f.write(&call, outcome);
        }
    }

    /// [`Member::handle_frame`], recorded.
    pub fn handle_frame(
        &mut self,
        frame: &SensorFrame,
        from: Origin,
        now_ns: u64,
    ) -> Result<Option<Rejected>, PersistError> {
        let result = self.member.handle_frame(frame, from, now_ns)?;
        let input = Input {
            from,
            now_ns,
            bytes: frame.wire_bytes_in_use(),
        };
        self.record(Call::Frame(input), &handled(&result));
        Ok(result)
    }

    /// [`Member::handle_relay`], recorded.
    pub fn handle_relay(
        &mut self,
        frame: &RelayFrame,
        from: Origin,
        now_ns: u64,
    ) -> Result<Option<Rejected>, PersistError> {
        let result = self.member.handle_relay(frame, from, now_ns)?;
        let input = Input {
            from,
            now_ns,
            bytes: frame.wire_bytes_in_use(),
        };
        self.record(Call::Relay(input), &handled(&result));
        Ok(result)
    }

    /// [`Member::handle_broadcast`], recorded.
    pub fn handle_broadcast(
        &mut self,
        frame: &GroupBroadcast,
        from: Origin,
        now_ns: u64,
    ) -> Result<Option<Rejected>, PersistError> {
        let result = self.member.handle_broadcast(frame, from, now_ns)?;
        let input = Input {
            from,
            now_ns,
            bytes: frame.wire_bytes_in_use(),
        };
        self.record(Call::Broadcast(input), &handled(&result));
        Ok(result)
    }

    /// [`Member::handle_heartbeat`], recorded.
    pub fn handle_heartbeat(
        &mut self,
        hb: &Heartbeat,
        from: Origin,
        now_ns: u64,
    ) -> Option<Rejected> {
        let result = self.member.handle_heartbeat(hb, from, now_ns);
        let input = Input {
            from,
            now_ns,
            bytes: hb.as_wire_bytes(),
        };
        self.record(Call::Heartbeat(input), &handled(&result));
        result
    }

    /// [`Member::handle_listing`], recorded.
    pub fn handle_listing(&mut self, alive: MemberSet, now_ns: u64) -> Result<(), PersistError> {
        self.member.handle_listing(alive, now_ns)?;
        let call = Call::Listing { alive, now_ns };
        self.record(call, &Outcome::Taken);
        Ok(())
    }

    /// [`Member::poll_timeout`].
    pub fn poll_timeout(&self) -> u64 {
        self.member.poll_timeout()
    }

    /// [`Member::handle_timeout`], recorded.
    pub fn handle_timeout(&mut self, now_ns: u64) -> Result<(), PersistError> {
        self.member.handle_timeout(now_ns)?;
        self.record(Call::Timeout { now_ns }, &Outcome::Taken);
        Ok(())
    }

    /// [`Member::leave`], recorded.
    pub fn leave(&mut self, now_ns: u64) -> Result<(), PersistError> {
        self.member.leave(now_ns)?;
        self.record(Call::Leave { now_ns }, &Outcome::Taken);
        Ok(())
    }

    /// [`Member::poll_transmit`], recorded when it has something to do: a poll with nothing
    /// pending changes nothing and gives nothing, and would be half of a robot's record.
    pub fn poll_transmit(&mut self, now_ns: u64) -> Result<Option<Transmit>, PersistError> {
        if !self.member.transmit_pending() {
            return Ok(None);
        }
        let transmit = self.member.poll_transmit(now_ns)?;
        if let Some(f) = self.flight.as_mut() {
            f.write(&Call::Poll { now_ns }, &outcome_of(transmit.as_ref()));
        }
        Ok(transmit)
    }

    /// Ends the record cleanly.
    pub fn close(&mut self) {
        if let Some(f) = self.flight.as_mut() {
            f.close();
        }
    }

    /// Why the recording stopped, once.
    pub fn take_error(&mut self) -> Option<FlightError> {
        self.flight.as_mut().and_then(FlightWriter::take_error)
    }
}
