use super::*;

const MS: u64 = 1_000_000;

fn id(n: u16) -> RobotId {
    RobotId::new(n).unwrap()
}

fn relay_of(outputs: Vec<Output>) -> RelayMsg {
    outputs
        .into_iter()
        .find_map(|o| match o {
            Output::Relay(m) => Some(m),
            _ => None,
        })
        .expect("a relay")
}

fn answers(outputs: &[Output]) -> usize {
    outputs
        .iter()
        .filter(|o| matches!(o, Output::Answer(_)))
        .count()
}

fn fresh(config: &SwarmConfig, n: u16) -> Brain {
    brain_for(config, id(n), RobotState::newborn(), Start::Fresh)
}

/// Three fresh brains with round 0 relayed up to the pivot; returns them and the relay to it.
fn up_to_the_pivot() -> (Vec<Brain>, RelayMsg) {
    let config = SwarmConfig::default();
    assert_eq!(config.swarm.robots, 3);
    let mut b: Vec<Brain> = (1..=3).map(|n| fresh(&config, n)).collect();
    let s = Sensation::default();
    let _ = b[1].on_frame(0, s.clone(), 10);
    let _ = b[2].on_frame(0, s.clone(), 10);
    let to_2 = relay_of(b[0].on_frame(0, s, 10).unwrap());
    let to_3 = relay_of(b[1].on_relay(to_2, 20).unwrap());
    (b, to_3)
}

/// Brains that hand each other their messages at once, as a perfect network would.
struct Swarm {
    brains: Vec<Option<Brain>>,
    now: u64,
    tick: u64,
    /// Every relay carried, `(from, to)`.
    relays: Vec<(u16, u16)>,
    /// Every broadcast carried.
    broadcasts: Vec<BroadcastMsg>,
}

impl Swarm {
    fn fresh(robots: u16) -> Self {
        let mut config = SwarmConfig::default();
        config.swarm.robots = robots;
        Self {
            brains: (1..=robots).map(|n| Some(fresh(&config, n))).collect(),
            now: 1_000 * MS,
            tick: 0,
            relays: Vec::new(),
            broadcasts: Vec::new(),
        }
    }

    fn brain(&mut self, n: u16) -> &mut Brain {
        self.brains[usize::from(n) - 1].as_mut().expect("alive")
    }

    /// Carries out `outputs` of robot `from`, and everything they cause.
    fn carry(&mut self, from: u16, outputs: Vec<Output>) {
        let mut queue: std::collections::VecDeque<(u16, Output)> =
            outputs.into_iter().map(|o| (from, o)).collect();
        while let Some((from, o)) = queue.pop_front() {
            let now = self.now;
            let more: Vec<(u16, Vec<Output>)> = match o {
                Output::Relay(m) => {
                    let to = m.to.get();
                    self.relays.push((from, to));
                    match self.brains[usize::from(to) - 1].as_mut() {
                        Some(b) => vec![(to, b.on_relay(m, now).unwrap_or_default())],
                        None => vec![],
                    }
                }
                Output::Broadcast(m) => {
                    self.broadcasts.push(m.clone());
                    self.deliver(from, m)
                }
                Output::SettleOwnRound => vec![(from, self.brain(from).settle_own_round())],
                Output::Applied(_) | Output::Answer(_) => vec![],
            };
            for (who, outs) in more {
                queue.extend(outs.into_iter().map(|o| (who, o)));
            }
        }
    }

    /// Hands broadcast `m` of robot `from` to every other living robot.
    fn deliver(&mut self, from: u16, m: BroadcastMsg) -> Vec<(u16, Vec<Output>)> {
        let now = self.now;
        self.brains
            .iter_mut()
            .flatten()
            .filter(|b| b.id().get() != from)
            .map(|b| {
                (
                    b.id().get(),
                    b.on_broadcast(m.clone(), now).unwrap_or_default(),
                )
            })
            .collect()
    }

    /// Every living robot hears every other's heartbeat, lists the nodes, and polls.
    fn housekeeping(&mut self) {
        let alive: MemberSet = self.brains.iter().flatten().map(Brain::id).collect();
        let beats: Vec<PeerBeat> = self
            .brains
            .iter()
            .flatten()
            .map(|b| PeerBeat {
                robot: b.id(),
                joining: b.joining(),
                incarnation: 1,
                seq: self.now,
                epoch: b.heartbeat_epoch(),
            })
            .collect();
        let now = self.now;
        for b in self.brains.iter_mut().flatten() {
            for beat in &beats {
                b.on_heartbeat(*beat, now);
            }
            b.on_liveness(alive, now);
        }
        let ids: Vec<u16> = self.brains.iter().flatten().map(|b| b.id().get()).collect();
        for n in ids {
            let out = self.brain(n).on_poll(now);
            self.carry(n, out);
        }
    }

    /// One tick: frames to every living robot, pivot first, and all that follows; then 10 ms.
    fn step(&mut self) {
        let mut ids: Vec<u16> = self.brains.iter().flatten().map(|b| b.id().get()).collect();
        ids.reverse();
        self.step_in(&ids);
    }

    /// One tick with frames to robots `ids` in that order.
    fn step_in(&mut self, ids: &[u16]) {
        let (tick, now) = (self.tick, self.now);
        for &n in ids {
            let out = self
                .brain(n)
                .on_frame(tick, Sensation::default(), now)
                .unwrap();
            self.carry(n, out);
        }
        self.tick += 1;
        self.now += 10 * MS;
        if self.tick.is_multiple_of(5) {
            self.housekeeping();
        }
    }

    fn run(&mut self, ticks: u64) {
        for _ in 0..ticks {
            self.step();
        }
    }

    /// Every living robot is in one epoch with all of them, and applied the last round due.
    fn settled(&self) -> Option<Epoch> {
        let living: Vec<&Brain> = self.brains.iter().flatten().collect();
        let epoch = living[0].group().roster.epoch();
        let last_round = (self.tick - 1) / 5;
        let all = living.iter().all(|b| {
            !b.joining()
                && b.group().roster.epoch() == epoch
                && b.group().roster.len() == living.len()
                && b.group().applied_round == Some(last_round)
        });
        all.then_some(epoch)
    }
}

#[test]
fn the_pivot_broadcasts_before_it_applies_the_round_to_itself() {
    let (mut b, to_3) = up_to_the_pivot();
    let closed = b[2].on_relay(to_3, 30).unwrap();
    assert!(matches!(
        closed[..],
        [Output::Broadcast(_), Output::SettleOwnRound]
    ));
    assert!(b[2].waiting(), "its own tick is not answered yet");
    assert_eq!(b[2].group().applied_round, None);
    let own = b[2].settle_own_round();
    assert!(matches!(&own[0], Output::Applied(a) if a.received_ns == 30 && a.members == 3));
    assert_eq!(answers(&own), 1);
    assert!(!b[2].waiting());
    assert_eq!(b[2].group().applied_round, Some(0));
    assert!(b[2].settle_own_round().is_empty(), "settled once");
}

#[test]
fn an_own_round_left_unsettled_is_settled_at_the_next_frame() {
    let (mut b, to_3) = up_to_the_pivot();
    let _ = b[2].on_relay(to_3, 30).unwrap();
    let next = b[2].on_frame(1, Sensation::default(), 40).unwrap();
    assert!(matches!(&next[0], Output::Applied(a) if a.received_ns == 30));
    assert_eq!(answers(&next), 2, "round 0's answer, then tick 1's");
    assert_eq!(b[2].group().applied_round, Some(0));
}

fn members(ids: &[u16]) -> MemberSet {
    ids.iter().map(|&i| id(i)).collect()
}

fn roster_without(outputs: &[Output]) -> Option<Vec<u16>> {
    outputs.iter().find_map(|o| match o {
        Output::Broadcast(m) if m.kind == BroadcastKind::Roster => {
            Some(m.outcome.next.order().iter().map(|r| r.get()).collect())
        }
        _ => None,
    })
}

fn beat(robot: u16, joining: bool, incarnation: u64, epoch: Option<Epoch>) -> PeerBeat {
    static SEQ: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    PeerBeat {
        robot: id(robot),
        joining,
        incarnation,
        seq: SEQ.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
        epoch,
    }
}

#[test]
fn a_peer_missing_from_the_first_listings_is_dead_only_after_the_deadline() {
    let config = SwarmConfig::default();
    let deadline_ns = config.liveness().deadline_ms * MS;
    let mut pivot = fresh(&config, 3);
    let not_1 = members(&[2, 3]);
    pivot.on_liveness(not_1, 0);
    assert_eq!(
        roster_without(&pivot.on_poll(1_000)),
        None,
        "robot 1 may be starting"
    );
    pivot.on_liveness(not_1, 0);
    let later = pivot.on_poll(1_000 + deadline_ns + 1);
    assert_eq!(roster_without(&later), Some(vec![2, 3]));
}

#[test]
fn a_peer_heard_after_a_listing_without_it_is_not_taken_for_dead() {
    let config = SwarmConfig::default();
    let mut pivot = fresh(&config, 3);
    let not_1 = members(&[2, 3]);
    // the listing came before robot 1 made its node; its heartbeat came after
    pivot.on_liveness(not_1, 0);
    assert_eq!(roster_without(&pivot.on_poll(1_000)), None);
    pivot.on_heartbeat(beat(1, false, 7, None), 2_000);
    assert_eq!(
        roster_without(&pivot.on_poll(3_000)),
        None,
        "robot 1 is alive after that listing"
    );
    // a listing without it again: never listed, it is dead only after the deadline
    pivot.on_liveness(not_1, 3_500);
    assert_eq!(roster_without(&pivot.on_poll(4_000)), None);
    let deadline_ns = config.liveness().deadline_ms * MS;
    let later = pivot.on_poll(1_000 + deadline_ns + 1);
    assert_eq!(roster_without(&later), Some(vec![2, 3]));
}

#[test]
fn a_restarted_peer_is_taken_back_at_the_next_listing_not_at_its_heartbeat() {
    let config = SwarmConfig::default();
    let mut pivot = fresh(&config, 3);
    let all: MemberSet = RobotId::all(3).collect();
    pivot.on_heartbeat(beat(1, false, 1, None), 500);
    pivot.on_liveness(all, 600);
    assert_eq!(roster_without(&pivot.on_poll(1_000)), None);
    pivot.on_liveness(members(&[2, 3]), 1_500);
    assert_eq!(roster_without(&pivot.on_poll(2_000)), Some(vec![2, 3]));
    // its next incarnation says it is back before any listing shows its new node, which
    // may not be whole yet
    pivot.on_heartbeat(beat(1, true, 2, None), 3_000);
    assert_eq!(roster_without(&pivot.on_poll(4_000)), None, "not yet");
    pivot.on_liveness(all, 4_500);
    assert_eq!(roster_without(&pivot.on_poll(5_000)), Some(vec![1, 2, 3]));
}

#[test]
fn a_peer_once_listed_and_then_missing_is_dead_at_once() {
    let config = SwarmConfig::default();
    let mut pivot = fresh(&config, 3);
    let all: MemberSet = RobotId::all(3).collect();
    pivot.on_liveness(all, 0);
    assert_eq!(roster_without(&pivot.on_poll(1_000)), None);
    pivot.on_liveness(members(&[2, 3]), 0);
    assert_eq!(roster_without(&pivot.on_poll(2_000)), Some(vec![2, 3]));
}

#[test]
fn a_member_restarted_before_anyone_heard_it_is_taken_back() {
    // robot 1 was killed within its first heartbeat; its second life waits to join while
    // the roster of epoch 1 still holds it
    let mut swarm = Swarm::fresh(3);
    let config = SwarmConfig::default();
    swarm.brains[0] = Some(brain_for(
        &config,
        id(1),
        RobotState::newborn(),
        Start::Rejoin,
    ));
    swarm.run(100);
    let epoch = swarm.settled().expect("every robot in one epoch, deciding");
    assert!(epoch.number >= 2, "{epoch}");
}

#[test]
fn a_pivot_never_heard_of_the_epoch_its_followers_were_told_of_takes_them_in_again() {
    let mut swarm = Swarm::fresh(3);
    swarm.run(20);
    let before = swarm.settled().expect("settled");
    // a broadcast in the pivot's name the pivot never sent: a newer epoch led by robot 3
    let roster = swarm.brain(1).group().roster.members();
    let forged = BroadcastMsg {
        kind: BroadcastKind::Roster,
        epoch: before,
        round: 0,
        tick: 0,
        pivot: id(3),
        outcome: RoundOutcome {
            gains: GroupGains { kp: 2.5, kd: 0.5 },
            verdict: None,
            decided_call: 0,
            next: Roster::new(before.next(id(3)), roster).unwrap(),
            succession: vec![id(2), id(1)],
            worst_slot_error: 0.0,
        },
        fold: RelayFold::new(),
        lead_pose: Pose2::default(),
        lead_speed: 0.0,
        lead_omega: 0.0,
        sent_ns: 0,
    };
    let now = swarm.now;
    for n in [1, 2] {
        let _ = swarm.brain(n).on_broadcast(forged.clone(), now);
    }
    assert_ne!(
        swarm.brain(1).group().roster.epoch(),
        swarm.brain(3).group().roster.epoch()
    );
    swarm.run(60);
    let after = swarm.settled().expect("back in one epoch, deciding");
    assert!(after > before.next(id(3)), "{after}");
    assert!(swarm.brain(1).counters().resyncs >= 1);
}

#[test]
fn two_robots_that_each_took_the_other_for_gone_and_never_heard_the_others_epoch_reunite() {
    let mut swarm = Swarm::fresh(2);
    swarm.run(20);
    let before = swarm.settled().expect("settled");
    // each is cut off from the other past the deadline: each goes on alone, in an epoch of
    // its own, and the announcements of both are lost
    let config = SwarmConfig::default();
    swarm.now += (config.liveness().deadline_ms + 1) * MS;
    let now = swarm.now;
    for n in [1, 2] {
        let _ = swarm.brain(n).on_poll(now);
    }
    let (e1, e2) = (
        swarm.brain(1).group().roster.epoch(),
        swarm.brain(2).group().roster.epoch(),
    );
    assert!(e1 > before && e2 > before && e1 != e2, "{e1} {e2}");
    assert!(swarm.brain(1).group().roster.len() == 1 && swarm.brain(2).group().roster.len() == 1);
    // the link is back: heartbeats, frames and rounds go through again
    swarm.run(100);
    let after = swarm.settled().expect("back in one epoch, deciding");
    assert!(after > e1.max(e2), "{after}");
}

#[test]
fn a_round_far_from_the_members_own_is_refused_and_poisons_nothing() {
    let mut swarm = Swarm::fresh(3);
    swarm.run(20);
    let epoch = swarm.settled().expect("settled");
    let g = swarm.brain(1).group().clone();
    let far = BroadcastMsg {
        kind: BroadcastKind::Round,
        epoch,
        round: u64::MAX,
        tick: u64::MAX,
        pivot: id(3),
        outcome: RoundOutcome {
            gains: GroupGains { kp: 2.5, kd: 0.5 },
            verdict: None,
            decided_call: 0,
            next: g.roster.clone(),
            succession: vec![],
            worst_slot_error: 0.0,
        },
        fold: {
            let mut f = RelayFold::new();
            f.add(Contribution {
                robot: id(3),
                kp: 2.5,
                kd: 0.5,
                mood: 0.5,
                p_exp_call_dl: 0.0,
                light: 0.0,
                hungry: false,
                slot_error: 0.0,
                stamp_ns: 0,
            })
            .unwrap();
            f
        },
        lead_pose: Pose2::default(),
        lead_speed: 0.0,
        lead_omega: 0.0,
        sent_ns: 0,
    };
    let now = swarm.now;
    let e = swarm.brain(1).on_broadcast(far.clone(), now).unwrap_err();
    assert!(matches!(e, Rejected::FarRound { .. }), "{e}");
    swarm.run(20);
    assert_eq!(swarm.settled(), Some(epoch), "rounds go on");
    // gains beyond their saturation, and gains that are not the fold's mean
    let mut absurd = far.clone();
    absurd.round = swarm.brain(1).group().applied_round.unwrap() + 1;
    absurd.outcome.gains = GroupGains {
        kp: 1e300,
        kd: -1e6,
    };
    let e = swarm
        .brain(1)
        .on_broadcast(absurd.clone(), now)
        .unwrap_err();
    assert!(
        matches!(e, Rejected::Malformed(FoldError::OutOfBounds { .. })),
        "{e}"
    );
    absurd.outcome.gains = GroupGains { kp: 9.0, kd: 5.0 };
    let e = swarm.brain(1).on_broadcast(absurd, now).unwrap_err();
    assert_eq!(e, Rejected::Inconsistent("group gains"));
}

#[test]
fn a_killed_pivot_is_replaced_above_every_epoch_heard_of() {
    let mut swarm = Swarm::fresh(3);
    swarm.run(20);
    // robot 1 has heard of epoch 9 somewhere (a heartbeat of a peer that was ahead)
    let now = swarm.now;
    let nine = Epoch {
        number: 9,
        pivot: id(2),
    };
    swarm
        .brain(1)
        .on_heartbeat(beat(2, true, 1, Some(nine)), now);
    swarm.brains[2] = None;
    swarm.run(60);
    let e = swarm.settled().expect("the two left go on");
    assert!(e.number >= 10, "{e}");
}

#[test]
fn a_follower_whose_heir_never_takes_over_asks_to_be_taken_in_again() {
    let mut swarm = Swarm::fresh(4);
    swarm.run(20);
    // robot 4 (the pivot) dies; robot 1 (first in line) is in another epoch of its own and
    // will not take over: the others must not wait for it for ever
    let own = Epoch {
        number: 40,
        pivot: id(1),
    };
    let alone = Roster::new(own, members(&[1])).unwrap();
    swarm.brain(1).group.roster = alone;
    swarm.brains[3] = None;
    swarm.run(100);
    assert!(swarm.settled().is_some(), "the three left decide again");
}

#[test]
fn relays_and_broadcasts_out_of_the_window_or_bounds_are_refused() {
    let (mut b, to_3) = up_to_the_pivot();
    let mut far = to_3.clone();
    far.round = 1000;
    assert!(matches!(
        b[2].on_relay(far, 30),
        Err(Rejected::FarRound { .. })
    ));
    let mut bad = to_3.clone();
    let c = bad.fold.contributions()[0];
    let mut f = RelayFold::new();
    f.add(Contribution { kp: 50.0, ..c }).unwrap();
    bad.fold = f;
    assert!(matches!(
        b[2].on_relay(bad, 30),
        Err(Rejected::Malformed(FoldError::OutOfBounds {
            field: "kp",
            ..
        }))
    ));
    assert!(
        b[2].on_relay(to_3, 30).is_ok(),
        "the genuine one still closes the round"
    );
}

/// The relays of one robot's chain, from its first member's frame to the pivot: the last
/// relay, to the pivot.
fn chain_to_the_pivot(b: &mut [Brain], chain: &[u16], now: u64) -> RelayMsg {
    let mut relay: Option<RelayMsg> = None;
    for &n in chain {
        let brain = &mut b[usize::from(n) - 1];
        let out = brain.on_frame(0, Sensation::default(), now).unwrap();
        relay = Some(match relay {
            None => relay_of(out),
            Some(m) => relay_of(brain.on_relay(m, now).unwrap()),
        });
    }
    relay.expect("a chain")
}

#[test]
fn sixteen_robots_relay_in_four_chains_and_the_pivot_decides_over_every_one() {
    for pivot_first in [true, false] {
        let mut swarm = Swarm::fresh(16);
        for _ in 0..10 {
            if pivot_first {
                swarm.step();
            } else {
                // every relay comes before its receiver's frame, the pivot's last
                swarm.step_in(&(1..=16).collect::<Vec<_>>());
            }
        }
        assert!(swarm.settled().is_some(), "pivot first: {pivot_first}");
        assert_eq!(swarm.broadcasts.len(), 2, "rounds at ticks 0 and 5");
        for b in &swarm.broadcasts {
            assert_eq!(b.fold.len(), 16, "eq. 13 and 14 over every member");
            assert_eq!(b.fold.group_gains(), Some(b.outcome.gains));
        }
        let into_pivot: std::collections::BTreeSet<u16> = swarm
            .relays
            .iter()
            .filter(|r| r.1 == 16)
            .map(|r| r.0)
            .collect();
        assert_eq!(into_pivot, [4, 8, 12, 15].into());
        assert_eq!(
            swarm.relays.len(),
            2 * 15,
            "one relay per follower per round"
        );
    }
}

#[test]
fn a_chains_last_member_killed_then_the_pivot_killed_the_swarm_reforms_each_time() {
    let mut swarm = Swarm::fresh(16);
    swarm.run(20);
    // robot 4 ends the first chain
    swarm.brains[3] = None;
    swarm.run(100);
    let e = swarm.settled().expect("the fifteen left go on");
    assert_eq!(swarm.broadcasts.last().map(|b| b.fold.len()), Some(15));
    swarm.brains[15] = None;
    swarm.run(100);
    let after = swarm
        .settled()
        .expect("the fourteen left go on under another pivot");
    assert!(after.pivot != id(16) && after > e, "{after} after {e}");
    assert_eq!(swarm.broadcasts.last().map(|b| b.fold.len()), Some(14));
}

#[test]
fn the_pivot_takes_one_fold_from_each_chain_and_none_that_speaks_for_it() {
    let config = {
        let mut c = SwarmConfig::default();
        c.swarm.robots = 16;
        c
    };
    let mut b: Vec<Brain> = (1..=16).map(|n| fresh(&config, n)).collect();
    let _ = b[15].on_frame(0, Sensation::default(), 10).unwrap();
    let from_15 = chain_to_the_pivot(&mut b, &[13, 14, 15], 10);
    assert_eq!(from_15.fold.len(), 3);
    assert!(b[15].on_relay(from_15.clone(), 20).unwrap().is_empty());
    assert!(
        matches!(b[15].on_relay(from_15, 21), Err(Rejected::Stale(0))),
        "a chain heard twice"
    );
    // robot 3 does not end a chain: its relay to the pivot is the wrong hop
    let mut to_3 = chain_to_the_pivot(&mut b, &[1, 2], 10);
    to_3.from = id(3);
    to_3.to = id(16);
    assert!(matches!(
        b[15].on_relay(to_3, 22),
        Err(Rejected::WrongHop { from: 3, to: 16 })
    ));

    // a fold that speaks for the pivot, or repeats who another chain spoke for, is left out
    let gathered_with = |fold: &RelayFold| {
        let mut gathered = RelayFold::new();
        let mut first = RelayFold::new();
        first.add(contribution(1)).unwrap();
        gather(&mut gathered, &first, id(16));
        gather(&mut gathered, fold, id(16));
        gathered.contributors()
    };
    let mut forged = RelayFold::new();
    forged.add(contribution(5)).unwrap();
    forged.add(contribution(16)).unwrap();
    assert_eq!(gathered_with(&forged), members(&[1]));
    let mut repeated = RelayFold::new();
    repeated.add(contribution(5)).unwrap();
    repeated.add(contribution(1)).unwrap();
    assert_eq!(gathered_with(&repeated), members(&[1]));
    let mut clean = RelayFold::new();
    clean.add(contribution(5)).unwrap();
    assert_eq!(gathered_with(&clean), members(&[1, 5]));
}

fn contribution(n: u16) -> Contribution {
    Contribution {
        robot: id(n),
        kp: 1.0,
        kd: 0.5,
        mood: 0.5,
        p_exp_call_dl: 0.0,
        light: 0.0,
        hungry: false,
        slot_error: 0.0,
        stamp_ns: 1,
    }
}
