//! A foreign process on a running swarm's services, as a stray tool or a hostile client would
//! be: each attack found against the swarm is sent again, and the swarm must go on deciding as
//! if nothing had come (in lockstep, byte for byte as a clean run).

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use anyhow::Context;
use formation::{Epoch, RobotId};
use ipc_types::messages::{
    ActuationFrame, ContributionEntry, GroupBroadcast, Heartbeat, PROTOCOL_VERSION, RelayFrame,
    SensorFrame, Status,
};
use simulator::sim::simulate_to_file;
use swarm_tests::{KilledOnDrop, Observer, TestSwarm, program, robot_id};

/// Generous enough that no healthy robot ever misses one, however loaded the machine.
const PATIENT: &str = "answer_deadline_ms = 30000\n";
const PATIENT_RELAY: &str = "[formation]\nrelay_timeout_ms = 30000\n";

fn epoch(number: u32, pivot: u16) -> anyhow::Result<u64> {
    Ok(Epoch {
        number,
        pivot: RobotId::new(pivot)?,
    }
    .to_wire())
}

/// The latest genuine broadcast, for forgeries to start from.
fn genuine(observer: &mut Observer) -> anyhow::Result<GroupBroadcast> {
    let end = Instant::now() + Duration::from_secs(30);
    while Instant::now() < end {
        if let Some(b) = observer.broadcasts().into_iter().rfind(|b| b.kind == 0) {
            return Ok(b);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    anyhow::bail!("no round broadcast within 30 s")
}

/// The broadcasts the issue found to wedge or poison the swarm, in the real pivot's name.
fn forged_broadcasts(real: &GroupBroadcast) -> anyhow::Result<Vec<GroupBroadcast>> {
    let current = Epoch::from_wire(real.epoch).context("a genuine epoch")?;
    // a newer epoch, the natural next one, naming the real pivot as pivot and lead
    let mut newer = *real;
    newer.kind = 1;
    newer.next_epoch = epoch(current.number + 1, real.pivot)?;
    newer.lead = real.pivot;
    // the same, naming a follower
    let mut follower = newer;
    follower.pivot = 1;
    follower.next_epoch = epoch(current.number + 1, 1)?;
    follower.lead = 1;
    // a round that never ends
    let mut endless = *real;
    endless.round = u64::MAX;
    // gains far beyond their saturation
    let mut absurd = *real;
    absurd.round += 1;
    absurd.kp_g = 1e300;
    absurd.kd_g = -1e6;
    Ok(vec![newer, follower, endless, absurd])
}

/// Heartbeats in robot 2's name (a new incarnation, fifty a second) and robot 3's (leaving).
fn forged_heartbeats(observer: &mut Observer) -> anyhow::Result<()> {
    for i in 0..50u64 {
        observer.send_heartbeat(Heartbeat {
            protocol: PROTOCOL_VERSION,
            robot_id: 2,
            status: Status::Joining as u8,
            incarnation: 1_000_000 + i,
            seq: i,
            sent_ns: ipc_types::process::monotonic_ns(),
            ..Heartbeat::default()
        })?;
        std::thread::sleep(Duration::from_millis(20));
    }
    observer.send_heartbeat(Heartbeat {
        protocol: PROTOCOL_VERSION,
        robot_id: 3,
        status: Status::Leaving as u8,
        ..Heartbeat::default()
    })
}

/// Relays claiming robot 1 on robot 2's service, as fast as they go.
fn relay_flood(observer: &mut Observer, real: &GroupBroadcast, count: usize) -> anyhow::Result<()> {
    let mut contributions = [ContributionEntry::default(); ipc_types::ROBOT_SLOTS];
    contributions[0] = ContributionEntry {
        robot_id: 1,
        kp: 2.5,
        kd: 0.5,
        mood: 0.9,
        stamp_ns: 1,
        ..ContributionEntry::default()
    };
    for i in 0..count as u64 {
        observer.send_relay(
            2,
            RelayFrame {
                from: 1,
                to: 2,
                count: 1,
                epoch: real.epoch,
                round: real.round + 1 + i % 3,
                tick: real.tick + 5,
                contributions,
                ..RelayFrame::default()
            },
        )?;
    }
    Ok(())
}

/// A sensor frame in the world's name, and an answer in robot 2's.
fn forged_world_traffic(observer: &mut Observer) -> anyhow::Result<()> {
    observer.send_frame(
        1,
        SensorFrame {
            protocol: PROTOCOL_VERSION,
            robot_id: 1,
            tick: 1_000_000,
            x: f64::NAN,
            ..SensorFrame::default()
        },
    )?;
    observer.send_actuation(
        2,
        ActuationFrame {
            protocol: PROTOCOL_VERSION,
            robot_id: 2,
            torque: 1e300,
            ..ActuationFrame::default()
        },
    )
}

/// What the robots say they dropped, once every robot has dropped at least `least`.
fn dropped_by_each(observer: &mut Observer, least: u32) -> BTreeMap<u16, u32> {
    let mut dropped = BTreeMap::new();
    let until = Instant::now() + Duration::from_secs(30);
    while Instant::now() < until && !(1..=3).all(|r| dropped.get(&r).is_some_and(|&d| d >= least)) {
        for h in observer.heartbeats() {
            dropped.insert(h.robot_id, h.dropped);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    dropped
}

#[test]
fn every_forged_message_is_dropped_counted_and_changes_nothing_at_all() -> anyhow::Result<()> {
    // long enough that the world is still running when the last forgery goes out
    let overlay = format!("[swarm]\nduration = 150.0\nseed = 3\n{PATIENT}{PATIENT_RELAY}");
    let mut swarm = TestSwarm::start("forged", &overlay)?;
    let mut observer = swarm.observer()?;
    observer.wait_for_tick(200, Duration::from_secs(60))?;
    let real = genuine(&mut observer)?;
    forged_world_traffic(&mut observer)?;
    for b in forged_broadcasts(&real)? {
        observer.send_broadcast(b, 3)?;
    }
    relay_flood(&mut observer, &real, 2_000)?;
    forged_heartbeats(&mut observer)?;
    let dropped = dropped_by_each(&mut observer, 4);
    drop(observer);
    swarm.wait_world(Duration::from_secs(180))?;
    let bytes = swarm.recording_bytes()?;
    let clean = swarm.dir().join("clean.bin");
    simulate_to_file(swarm.config(), &clean)?;
    let log = swarm.log("world");
    swarm.finish(Duration::from_secs(2))?;
    assert!(
        (1..=3).all(|r| dropped.get(&r).is_some_and(|&d| d >= 4)),
        "every robot counts what it dropped: {dropped:?}"
    );
    assert!(
        log.contains("dropped a sample whose publisher does not hold"),
        "the world drops too:\n{log}"
    );
    assert!(
        bytes == std::fs::read(&clean)?,
        "the forged messages changed the run"
    );
    Ok(())
}

/// Rounds of the full roster among `seen`, each from the pivot its epoch names.
fn full_rounds(seen: &[GroupBroadcast], n: usize) -> usize {
    seen.iter()
        .filter(|b| b.kind == 0 && usize::from(b.count) == n && b.roster_in_use().len() == n)
        .count()
}

#[test]
fn in_real_time_the_rounds_go_on_through_forged_epochs_rounds_gains_and_floods()
-> anyhow::Result<()> {
    let mut swarm = TestSwarm::start(
        "forged-rt",
        "[swarm]\nclock = \"realtime\"\nduration = 0.0\n",
    )?;
    let mut observer = swarm.observer()?;
    observer.wait_for_tick(100, Duration::from_secs(60))?;
    let real = genuine(&mut observer)?;
    for b in forged_broadcasts(&real)? {
        observer.send_broadcast(b, 3)?;
    }
    relay_flood(&mut observer, &real, 20_000)?;
    let _ = observer.broadcasts();
    // a round every 50 ms: within the bound of a second after the last message, and in the
    // second after that, rounds of all three
    let sent = Instant::now();
    let mut seen = Vec::new();
    while sent.elapsed() < Duration::from_secs(2) {
        seen.extend(observer.broadcasts());
        std::thread::sleep(Duration::from_millis(2));
    }
    let epochs: Vec<u64> = seen.iter().map(|b| b.epoch).collect();
    drop(observer);
    swarm.finish(Duration::from_secs(2))?;
    assert!(
        full_rounds(&seen, 3) >= 25,
        "{} rounds of three in 2 s; epochs {epochs:x?}",
        full_rounds(&seen, 3)
    );
    assert!(
        epochs.iter().all(|&e| e == real.epoch),
        "the forged epochs moved the swarm: {epochs:x?}"
    );
    Ok(())
}

/// Every byte of `v` as it lies in memory, as any reader of the shared memory sees it.
#[allow(unsafe_code)]
fn bytes_of<T: Copy>(v: &T) -> &[u8] {
    // SAFETY: `v` is a live, initialised value of a `#[repr(C)]` message type with no padding
    // (checked at compile time in ipc-types), read for its size only
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), std::mem::size_of::<T>()) }
}

#[test]
fn a_published_sample_read_raw_holds_nothing_its_sender_did_not_write() -> anyhow::Result<()> {
    let mut swarm = TestSwarm::start("raw", "[swarm]\nduration = 0.0\n")?;
    let mut observer = swarm.observer()?;
    let b = genuine(&mut observer)?;
    let h = *observer.heartbeats().last().context("a heartbeat")?;
    drop(observer);
    swarm.finish(Duration::from_secs(2))?;
    let raw = bytes_of(&b);
    let reserved = std::mem::offset_of!(GroupBroadcast, _reserved);
    assert_eq!(&raw[reserved..reserved + 2], &[0, 0]);
    let contributions = std::mem::offset_of!(GroupBroadcast, contributions);
    let entry = std::mem::size_of::<ContributionEntry>();
    let pad = std::mem::offset_of!(ContributionEntry, _reserved);
    for i in 0..ipc_types::ROBOT_SLOTS {
        let at = contributions + i * entry + pad;
        assert_eq!(&raw[at..at + 5], &[0; 5], "contribution {i}");
    }
    // entries beyond the count are all zero: nothing of the sender's memory leaks
    let unused = contributions + usize::from(b.count) * entry;
    assert!(
        raw[unused..].iter().all(|&x| x == 0),
        "unused entries hold bytes"
    );
    let raw = bytes_of(&h);
    let reserved = std::mem::offset_of!(Heartbeat, _reserved);
    assert_eq!(&raw[reserved..reserved + 3], &[0, 0, 0]);
    Ok(())
}

#[test]
fn a_fault_plan_strikes_the_robot_it_names_not_the_process_a_stranger_names() -> anyhow::Result<()>
{
    let mut swarm = TestSwarm::start(
        "inject",
        &format!("[swarm]\nduration = 0.0\nclock = \"realtime\"\n{PATIENT}{PATIENT_RELAY}"),
    )?;
    let mut observer = swarm.observer()?;
    let at = observer
        .wait_for_tick(100, Duration::from_secs(60))?
        .sim_time;
    let real = swarm
        .running()
        .robot_pid(robot_id(2))
        .context("robot 2's process")?;
    // a process the stranger would have the plan kill
    let bystander = KilledOnDrop(
        std::process::Command::new("sleep")
            .arg("60")
            .spawn()
            .context("starting a bystander")?,
    );
    let plan = swarm.dir().join("plan.txt");
    std::fs::write(&plan, format!("kill robot-2 at {:.2} s\n", at + 1.0))?;
    let inject = program("swarm")?
        .args([
            "inject",
            "--swarm",
            swarm.namespace().id(),
            "--robots",
            "3",
            "--plan",
        ])
        .arg(&plan)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .context("starting swarm inject")?;
    // heartbeats in robot 2's name, with the bystander's pid, until the plan is done
    let until = Instant::now() + Duration::from_secs(30);
    let mut inject = KilledOnDrop(inject);
    let mut seq = 0;
    while inject.0.try_wait()?.is_none() && Instant::now() < until {
        seq += 1;
        observer.send_heartbeat(Heartbeat {
            protocol: PROTOCOL_VERSION,
            robot_id: 2,
            status: Status::Member as u8,
            pid: bystander.0.id(),
            seq,
            sent_ns: ipc_types::process::monotonic_ns(),
            ..Heartbeat::default()
        })?;
        std::thread::sleep(Duration::from_millis(1));
    }
    // a few lines: the pipe cannot fill and hold swarm inject up before it is read
    let status = inject.0.wait()?;
    let mut said = String::new();
    std::io::Read::read_to_string(
        &mut inject.0.stdout.take().context("swarm inject's output")?,
        &mut said,
    )?;
    assert!(status.success(), "swarm inject: {said}");
    assert!(
        said.contains(&format!("kill robot-2 (pid {real}")),
        "the plan struck another process: {said}"
    );
    assert!(
        swarm_tests::process_exists(bystander.0.id()),
        "the bystander was killed"
    );
    swarm.finish(Duration::from_secs(5))?;
    Ok(())
}
