//! Who belongs: a pivot lets go of members gone and takes in robots waiting to join; a follower
//! whose pivot is gone takes over when it is next in line; a robot that finds itself in an
//! epoch its pivot does not hold, or whose pivot is gone with nobody taking over, or that hears
//! another robot in a newer epoch, asks to be taken in again.

use formation::{GroupGains, MemberSet, RelayFold, RobotId, Roster, RoundOutcome};

use super::{Brain, BroadcastKind, BroadcastMsg, MemberRole, Output, Resync, alone};

impl Brain {
    /// Looks for members gone and robots waiting to join: a pivot changes its roster in a new
    /// epoch; a follower whose pivot is gone takes over if it is first in the succession, and
    /// one that finds itself in an epoch its pivot does not hold rejoins.
    pub fn on_poll(&mut self, now_ns: u64) -> Vec<Output> {
        self.peers.look(now_ns);
        self.epoch_since_ns.get_or_insert(now_ns);
        if self.joining {
            return self.form_among_joiners(now_ns);
        }
        match self.role() {
            // a robot left alone in its roster takes in whoever comes back
            MemberRole::Pivot | MemberRole::Solo => self.lead_poll(now_ns),
            MemberRole::Follower => self.follow_poll(now_ns),
        }
    }

    /// The members of the roster, other than this robot, that have lost their place.
    fn lost_members(&self, now_ns: u64) -> Vec<RobotId> {
        self.group
            .roster
            .order()
            .iter()
            .copied()
            .filter(|&r| r != self.id && self.peers.lost(r, now_ns))
            .collect()
    }

    fn lead_poll(&mut self, now_ns: u64) -> Vec<Output> {
        if self.someone_ahead(now_ns) {
            // ours is behind, and the newer epoch's pivot takes us in
            return self.resync(now_ns, Resync::Ahead);
        }
        let lost = self.lost_members(now_ns);
        let joiners = self.joiners(now_ns);
        if lost.is_empty() && joiners.is_empty() {
            return Vec::new();
        }
        let mut members = self.group.roster.members();
        for r in &lost {
            members.remove(*r);
        }
        for j in joiners.iter() {
            members.insert(j);
        }
        self.change_roster(members, now_ns)
    }

    /// Whether `robot` says it waits to join, in a heartbeat sent after it could have heard of
    /// this robot's epoch: one sent before says nothing of it.
    fn waits_to_join(&self, robot: formation::RobotId, now_ns: u64) -> bool {
        let mine = self.group.roster.epoch();
        let settled = self
            .epoch_since_ns
            .is_some_and(|t| now_ns.saturating_sub(t) >= self.resync_ns);
        self.peers
            .get(robot)
            .is_some_and(|p| p.joining && (settled || p.epoch.is_some_and(|e| e >= mine)))
    }

    fn follow_poll(&mut self, now_ns: u64) -> Vec<Output> {
        let pivot = self.group.roster.pivot();
        let pivot_joining = self.waits_to_join(pivot, now_ns);
        if !self.peers.lost(pivot, now_ns) && !pivot_joining {
            self.orphaned_since = None;
            // its heartbeats name another epoch than ours: ours is not one it holds
            if self.peers.disagrees(pivot, now_ns, self.resync_ns) {
                return self.resync(now_ns, Resync::PivotElsewhere);
            }
            if self.someone_ahead(now_ns) {
                return self.resync(now_ns, Resync::Ahead);
            }
            return Vec::new();
        }
        let lost = self.lost_members(now_ns);
        // the first living robot of the succession (then of the roster) takes over
        let heir = self
            .group
            .succession
            .iter()
            .chain(self.group.roster.followers())
            .copied()
            .find(|&r| {
                r != pivot && !lost.contains(&r) && (r == self.id || !self.waits_to_join(r, now_ns))
            });
        if heir == Some(self.id) {
            let mut members = self.group.roster.members();
            for r in lost.iter().chain([&pivot]) {
                members.remove(*r);
            }
            self.counters.takeovers += 1;
            return self.change_roster(members, now_ns);
        }
        // the heir may be in another epoch, or gone too: wait for it, not for ever
        let since = *self.orphaned_since.get_or_insert(now_ns);
        if now_ns.saturating_sub(since) >= self.resync_ns {
            return self.resync(now_ns, Resync::Orphaned);
        }
        Vec::new()
    }

    /// Whether another robot, in an epoch and not waiting to join, has heartbeaten a newer
    /// epoch than this robot's for the resync time: a member whose pivot's announcement never
    /// came here, or a robot that went on alone while cut off from this one. The newest epoch
    /// is the one every robot ends in, so its holders never leave it this way.
    fn someone_ahead(&self, now_ns: u64) -> bool {
        let mine = self.group.roster.epoch();
        self.peers.others().any(|(r, p)| {
            !p.joining
                && p.epoch.is_some_and(|e| e > mine)
                && self.peers.disagrees(r, now_ns, self.resync_ns)
                && !self.peers.gone(r, now_ns)
        })
    }

    /// Leaves an epoch nobody holds for it, to be taken in again by whoever leads.
    fn resync(&mut self, now_ns: u64, why: Resync) -> Vec<Output> {
        self.counters.resyncs += 1;
        self.last_resync = Some(why);
        self.joining = true;
        self.joining_since = Some(now_ns);
        self.group.roster = alone(self.id);
        self.entered_epoch(now_ns);
        // the round this tick waited for will not come: go on without it
        match self.pending.take() {
            Some(p) => {
                self.counters.cut_short += 1;
                vec![self.answer(p.tick, &p.sensation, p.learned)]
            }
            None => Vec::new(),
        }
    }

    /// Robots alive and waiting to be taken in. A member of the roster that says it waits has
    /// lost its place (it was restarted, or it found its epoch held by nobody); it is taken in
    /// once it has heard of this epoch and still waits, or once the epoch has stood long
    /// enough for it to hear of it, so that a heartbeat sent before it did is not mistaken for
    /// one sent after.
    fn joiners(&self, now_ns: u64) -> MemberSet {
        let roster = &self.group.roster;
        self.peers
            .others()
            .filter(|(id, p)| {
                // a restarted robot is taken in once a listing shows its node: one killed
                // again while it opened its ports would otherwise leave them to nobody
                p.joining
                    && p.alive != Some(false)
                    && !self.peers.gone(*id, now_ns)
                    && (!roster.contains(*id) || p.restarted || self.waits_to_join(*id, now_ns))
            })
            .map(|(id, _)| id)
            .collect()
    }

    /// A robot waiting to join with every other robot alive also waiting: nobody will take
    /// them in, so the lowest id forms an epoch of them all, after the highest it heard of.
    fn form_among_joiners(&mut self, now_ns: u64) -> Vec<Output> {
        let since = *self.joining_since.get_or_insert(now_ns);
        if now_ns.saturating_sub(since) < self.peers.deadline_ns() {
            // time to hear a pivot, if there is one
            return Vec::new();
        }
        let mut members = MemberSet::from_iter([self.id]);
        for (id, p) in self.peers.others() {
            if p.alive.is_none() {
                // not listed yet: we cannot know who is alive
                return Vec::new();
            }
            if self.peers.gone(id, now_ns) || p.alive != Some(true) {
                continue;
            }
            if p.heard_ns.is_none() || !p.joining {
                // not heard yet, or in an epoch: it may yet take us in
                return Vec::new();
            }
            members.insert(id);
        }
        if members.len() < 2 || members.iter().next() != Some(self.id) {
            return Vec::new();
        }
        self.joining = false;
        self.joining_since = None;
        self.change_roster(members, now_ns)
    }

    /// Announces the roster `members` with this robot as pivot, in a new epoch numbered above
    /// every epoch it has heard of.
    fn change_roster(&mut self, mut members: MemberSet, now_ns: u64) -> Vec<Output> {
        members.insert(self.id);
        let current = self.group.roster.epoch();
        let Ok(next) = Roster::new(current.next_above(self.epoch_floor(), self.id), members) else {
            return Vec::new();
        };
        let succession = self.succession_for(&next);
        let gains = self.group.gains.unwrap_or_else(|| {
            let place = self.phy.place_of(self.last_pose.x, self.last_pose.y);
            let g = self.state.conceptual.gains_at(&self.phy, place);
            GroupGains { kp: g.kp, kd: g.kd }
        });
        self.counters.roster_changes += 1;
        let msg = BroadcastMsg {
            kind: BroadcastKind::Roster,
            epoch: current,
            round: self.group.applied_round.unwrap_or(0),
            tick: self.pending.as_ref().map_or(0, |p| p.tick),
            pivot: self.id,
            outcome: RoundOutcome {
                gains,
                verdict: None,
                decided_call: self.group.decided_call,
                next,
                succession,
                worst_slot_error: self.group.worst_slot_error,
            },
            fold: RelayFold::new(),
            lead_pose: self.last_pose,
            lead_speed: self.state.working.last_speed,
            lead_omega: 0.0,
            sent_ns: now_ns,
        };
        self.joining = false;
        let mut out = vec![Output::Broadcast(msg.clone())];
        out.extend(self.apply(msg, now_ns, false));
        out
    }

    /// Who takes over from this robot as pivot of `next`: the members by the light of the last
    /// round, then the rest in relay order.
    fn succession_for(&self, next: &Roster) -> Vec<RobotId> {
        let members = next.members();
        let mut by_light: Vec<(RobotId, f64)> = self
            .last_lights
            .iter()
            .copied()
            .filter(|(r, _)| *r != self.id && members.contains(*r))
            .collect();
        by_light.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        let mut succession: Vec<RobotId> = by_light.into_iter().map(|(r, _)| r).collect();
        for r in next.followers() {
            if !succession.contains(r) {
                succession.push(*r);
            }
        }
        succession
    }
}
