//! Faults with real processes: robots killed, stopped and restarted; the swarm finds them,
//! re-forms without them, takes them back with their memory, and leaves nothing behind.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::time::{Duration, Instant};
use supervisor::run_dir::RunDir;

use anyhow::{Context, bail};
use formation::{Epoch, RobotId};
use ipc_types::messages::{GroupBroadcast, Heartbeat};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use robot_mind::persist::{Journal, journal_records, memory_digest, restore, robot_dir};
use swarm_tests::{Observer, TestSwarm, program, robot_id};
use world_engine::recording::Record;

/// Real time, until stopped: faults land in wall time, as they do in a deployment.
const REALTIME: &str = "[swarm]\nclock = \"realtime\"\nduration = 0.0\n";
/// Lockstep, until stopped: the fastest way through many faults.
const LOCKSTEP: &str = "[swarm]\nduration = 0.0\n";

fn epoch_of(wire: u64) -> anyhow::Result<Epoch> {
    Epoch::from_wire(wire).with_context(|| format!("{wire:#x} is not an epoch"))
}

/// Collects broadcasts until one satisfies `pred`; returns everything seen and that one.
fn until(
    observer: &mut Observer,
    timeout: Duration,
    what: &str,
    pred: impl Fn(&GroupBroadcast) -> bool,
) -> anyhow::Result<(Vec<GroupBroadcast>, GroupBroadcast)> {
    let end = Instant::now() + timeout;
    let mut seen = Vec::new();
    while Instant::now() < end {
        for b in observer.broadcasts() {
            seen.push(b);
            if pred(&b) {
                return Ok((seen, b));
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let last = seen.last().map(|b| (b.roster_in_use().to_vec(), b.lead));
    bail!("no broadcast {what} within {timeout:?} (last roster and lead: {last:?})")
}

/// The newest broadcast of a complete roster of `n`, after the swarm has settled.
fn settled(observer: &mut Observer, n: usize) -> anyhow::Result<GroupBroadcast> {
    until(observer, Duration::from_secs(60), "of a full roster", |b| {
        b.kind == 0 && b.roster_in_use().len() == n && usize::from(b.count) == n
    })?;
    // the last one seen, so that the succession is current
    std::thread::sleep(Duration::from_millis(60));
    let mut last = None;
    for b in observer.broadcasts() {
        last = Some(b);
    }
    last.context("broadcasts stopped")
}

/// Every epoch number the robots acted in, with who acted as its pivot.
fn pivots_by_epoch(records: &[Record]) -> anyhow::Result<BTreeMap<u32, BTreeSet<u16>>> {
    let mut pivots: BTreeMap<u32, BTreeSet<u16>> = BTreeMap::new();
    for r in records {
        if let Record::Tick(t) = r {
            for a in t.actuations.iter().filter(|a| a.role == 2) {
                let e = epoch_of(a.epoch)?;
                assert_eq!(e.pivot.get(), a.robot, "tick {}: {a:?}", t.tick);
                pivots.entry(e.number).or_default().insert(a.robot);
            }
        }
    }
    Ok(pivots)
}

fn assert_one_pivot_per_epoch(records: &[Record]) -> anyhow::Result<()> {
    let pivots = pivots_by_epoch(records)?;
    assert!(!pivots.is_empty(), "nobody ever acted as pivot");
    for (epoch, who) in &pivots {
        assert_eq!(who.len(), 1, "epoch {epoch} had pivots {who:?}");
    }
    Ok(())
}

/// The round broadcasts among `seen` complete over exactly `members`, with their mean.
fn assert_rounds_over(seen: &[GroupBroadcast], members: &[u16]) {
    let rounds: Vec<_> = seen.iter().filter(|b| b.kind == 0).collect();
    assert!(rounds.len() >= 5, "only {} rounds", rounds.len());
    for b in rounds {
        let c = &b.contributions[..usize::from(b.count)];
        let mut ids: Vec<u16> = c.iter().map(|c| c.robot_id).collect();
        ids.sort_unstable();
        assert_eq!(ids, members, "round {}", b.round);
        let n = c.len() as f64;
        assert_eq!(b.kp_g, c.iter().map(|c| c.kp).sum::<f64>() / n);
        assert_eq!(b.kd_g, c.iter().map(|c| c.kd).sum::<f64>() / n);
    }
}

/// The broadcasts of the next `n` rounds.
fn next_rounds(observer: &mut Observer, n: usize) -> anyhow::Result<Vec<GroupBroadcast>> {
    let end = Instant::now() + Duration::from_secs(30);
    let mut seen = Vec::new();
    while seen
        .iter()
        .filter(|b: &&GroupBroadcast| b.kind == 0)
        .count()
        < n
    {
        if Instant::now() > end {
            bail!("only {} rounds in 30 s", seen.len());
        }
        seen.extend(observer.broadcasts());
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(seen)
}

#[test]
fn a_killed_follower_is_found_and_the_two_left_go_on() -> anyhow::Result<()> {
    let mut swarm = TestSwarm::start("kill-follower", REALTIME)?;
    let mut observer = swarm.observer()?;
    let before = settled(&mut observer, 3)?;
    let follower = *before
        .roster_in_use()
        .iter()
        .find(|&&r| r != before.lead)
        .context("a follower")?;
    let killed = Instant::now();
    swarm.running().kill_robot(robot_id(follower))?;
    let (_, reformed) = until(&mut observer, Duration::from_secs(10), "without it", |b| {
        !b.roster_in_use().contains(&follower)
    })?;
    let found = killed.elapsed();
    let survivors: Vec<u16> = (1..=3).filter(|&r| r != follower).collect();
    let mut left = reformed.roster_in_use().to_vec();
    left.sort_unstable();
    assert_eq!(left, survivors);
    assert!(epoch_of(reformed.next_epoch)? > epoch_of(before.next_epoch)?);
    assert_eq!(
        reformed.lead, before.lead,
        "a follower's death moves no lead"
    );
    let after = next_rounds(&mut observer, 10)?;
    assert_rounds_over(&after, &survivors);
    let status = observer.latest().context("a status")?;
    assert_eq!(status.robots_present, 2);
    drop(observer);
    swarm.finish(Duration::from_secs(2))?;
    assert!(found < Duration::from_secs(3), "found after {found:?}");

    // the world held the dead robot's body still: where it was last sensed is about where
    // the run left it, seconds later
    let records = swarm.recording()?;
    let last_seen = records
        .iter()
        .rev()
        .find_map(|r| match r {
            Record::Tick(t) => t.frames.iter().find(|f| f.robot == follower),
            _ => None,
        })
        .context("frames of the follower")?;
    let report = RunDir::at(swarm.dir())
        .read_world_report()
        .context("the world's report")?;
    let (x, y, _) = report
        .robots
        .get(usize::from(follower - 1))
        .context("the follower's summary")?
        .final_pose;
    let moved = (x - last_seen.x).hypot(y - last_seen.y);
    assert!(
        moved < 0.05,
        "the body moved {moved} m after its robot died"
    );
    assert_one_pivot_per_epoch(&records)
}

#[test]
fn a_killed_pivot_gives_one_new_pivot_and_the_relay_reforms_over_the_survivors()
-> anyhow::Result<()> {
    let mut swarm = TestSwarm::start("kill-pivot", REALTIME)?;
    let mut observer = swarm.observer()?;
    let before = settled(&mut observer, 3)?;
    let old = before.lead;
    let heir = before.succession[..usize::from(before.succession_len)]
        .iter()
        .copied()
        .find(|&r| r != old)
        .context("a successor")?;
    swarm.running().kill_robot(robot_id(old))?;
    let (_, reformed) = until(
        &mut observer,
        Duration::from_secs(10),
        "from a new pivot",
        |b| b.pivot != old && !b.roster_in_use().contains(&old),
    )?;
    assert_eq!(
        reformed.pivot,
        heir,
        "the most lit survivor takes over ({:?})",
        &before.succession[..usize::from(before.succession_len)]
    );
    let survivors: Vec<u16> = (1..=3).filter(|&r| r != old).collect();
    let after = next_rounds(&mut observer, 10)?;
    assert_rounds_over(&after, &survivors);
    // the relay runs follower -> pivot: the follower's stamp comes first
    for b in after.iter().filter(|b| b.kind == 0) {
        let c = &b.contributions[..usize::from(b.count)];
        let first = c.iter().min_by_key(|c| c.stamp_ns).context("a stamp")?;
        assert_ne!(first.robot_id, b.pivot, "round {}", b.round);
    }
    drop(observer);
    swarm.finish(Duration::from_secs(2))?;
    assert_one_pivot_per_epoch(&swarm.recording()?)
}

#[test]
fn twelve_robots_relay_as_chains_and_reform_when_a_chains_last_and_then_the_pivot_are_killed()
-> anyhow::Result<()> {
    let overlay = "[swarm]\nclock = \"realtime\"\nduration = 0.0\nrobots = 12\n";
    let mut swarm = TestSwarm::start("kill-chains", overlay)?;
    let mut observer = swarm.observer()?;
    let before = settled(&mut observer, 12)?;
    let all: Vec<u16> = (1..=12).collect();
    let rounds = next_rounds(&mut observer, 20)?;
    assert_rounds_over(&rounds, &all);
    // eleven followers run as chains of four, four and three: the chains run side by side,
    // so a later chain's first stamps before an earlier chain's last, which one chain of
    // eleven, stamping in roster order, never does
    let followers: Vec<u16> = all.iter().copied().filter(|&r| r != before.lead).collect();
    assert_eq!(formation::chain_len(followers.len()), 4);
    let side_by_side = rounds.iter().filter(|b| b.kind == 0).any(|b| {
        let stamp = |robot: u16| {
            b.contributions[..usize::from(b.count)]
                .iter()
                .find(|c| c.robot_id == robot)
                .map(|c| c.stamp_ns)
        };
        stamp(followers[4]) < stamp(followers[3]) || stamp(followers[8]) < stamp(followers[7])
    });
    assert!(side_by_side, "twenty rounds relayed as one chain");
    let tail = followers[3];
    swarm.running().kill_robot(robot_id(tail))?;
    let (_, without_tail) = until(&mut observer, Duration::from_secs(10), "without it", |b| {
        b.kind == 0 && !b.roster_in_use().contains(&tail) && b.roster_in_use().len() == 11
    })?;
    let eleven: Vec<u16> = all.iter().copied().filter(|&r| r != tail).collect();
    assert_rounds_over(&next_rounds(&mut observer, 10)?, &eleven);
    let old = without_tail.lead;
    swarm.running().kill_robot(robot_id(old))?;
    until(
        &mut observer,
        Duration::from_secs(10),
        "from a new pivot",
        |b| b.kind == 0 && b.pivot != old && b.roster_in_use().len() == 10,
    )?;
    let ten: Vec<u16> = eleven.iter().copied().filter(|&r| r != old).collect();
    assert_rounds_over(&next_rounds(&mut observer, 10)?, &ten);
    drop(observer);
    swarm.finish(Duration::from_secs(2))?;
    assert_one_pivot_per_epoch(&swarm.recording()?)
}

#[test]
fn a_pivot_stopped_past_the_deadline_is_replaced_and_rejoins_as_a_follower() -> anyhow::Result<()> {
    let mut swarm = TestSwarm::start("stop-pivot", REALTIME)?;
    let deadline = Duration::from_millis(swarm.config().liveness().deadline_ms);
    let mut observer = swarm.observer()?;
    let before = settled(&mut observer, 3)?;
    let old = before.lead;
    let stopped = Instant::now();
    swarm
        .running()
        .signal_robot(robot_id(old), Signal::SIGSTOP)?;
    let (_, replaced) = until(
        &mut observer,
        Duration::from_secs(10),
        "from a new pivot",
        |b| b.pivot != old,
    )?;
    let found = stopped.elapsed();
    assert!(!replaced.roster_in_use().contains(&old));
    // hung well past the deadline, then back
    std::thread::sleep((deadline * 4).saturating_sub(stopped.elapsed()));
    swarm
        .running()
        .signal_robot(robot_id(old), Signal::SIGCONT)?;
    let (_, back) = until(
        &mut observer,
        Duration::from_secs(10),
        "with the old pivot back",
        |b| b.roster_in_use().contains(&old),
    )?;
    assert_ne!(back.lead, old, "it came back as a follower");
    assert_eq!(back.roster_in_use().len(), 3);
    next_rounds(&mut observer, 5)?;
    let logs = swarm.logs();
    drop(observer);
    swarm.finish(Duration::from_secs(2))?;
    // the deadline runs from the last heartbeat heard, up to one period before the stop
    let heartbeat = Duration::from_millis(swarm.config().liveness().heartbeat_ms);
    assert!(
        found >= deadline.saturating_sub(heartbeat) && found < deadline + Duration::from_secs(2),
        "a hung pivot found after {found:?} (deadline {deadline:?}, heartbeat {heartbeat:?})"
    );
    let records = swarm.recording()?;
    assert_one_pivot_per_epoch(&records).with_context(|| logs.clone())?;
    // it never acted as pivot again in an epoch where another led
    let pivots = pivots_by_epoch(&records)?;
    let replaced_in = epoch_of(replaced.next_epoch)?.number;
    assert!(
        pivots
            .range(replaced_in..)
            .all(|(_, who)| !who.contains(&old) || who.len() == 1),
        "{pivots:?}"
    );
    Ok(())
}

/// Waits for a heartbeat of `robot` that satisfies `pred`.
fn heartbeat_of(
    observer: &mut Observer,
    robot: u16,
    timeout: Duration,
    pred: impl Fn(&Heartbeat) -> bool,
) -> anyhow::Result<Heartbeat> {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if let Some(h) = observer
            .heartbeats()
            .into_iter()
            .rfind(|h| h.robot_id == robot && pred(h))
        {
            return Ok(h);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    bail!("no such heartbeat of robot-{robot} within {timeout:?}")
}

fn signal_world(swarm: &mut TestSwarm, signal: Signal) -> anyhow::Result<()> {
    let pid = swarm.running().world_pid().context("the world runs")?;
    kill(Pid::from_raw(pid as i32), signal)?;
    Ok(())
}

#[test]
fn a_robot_killed_and_restarted_twenty_times_comes_back_with_all_it_had_learned()
-> anyhow::Result<()> {
    // compaction every few records, so that snapshots are restored as well as journals
    let overlay = format!("{LOCKSTEP}[memory]\ncompact_every = 8\n");
    let mut swarm = TestSwarm::start("respawn-memory", &overlay)?;
    let state = swarm.state_dir();
    let robot = 2;
    let mut observer = swarm.observer()?;
    observer.wait_for_tick(200, Duration::from_secs(60))?;
    let mut learned = Vec::new();
    for cycle in 0..20 {
        // with the world stopped nothing new is sensed, so nothing new is learned: the
        // robot's heartbeats then tell exactly what it holds
        signal_world(&mut swarm, Signal::SIGSTOP)?;
        let quiet = ipc_types::process::monotonic_ns() + 150_000_000;
        let held = heartbeat_of(&mut observer, robot, Duration::from_secs(10), |h| {
            h.sent_ns > quiet
        })?;
        swarm.running().kill_robot(robot_id(robot))?;
        let on_disk = restore(&state, RobotId::new(robot)?)?;
        assert_eq!(
            memory_digest(&on_disk.memory),
            held.memory_digest,
            "cycle {cycle}: the journal holds what the robot held"
        );
        swarm.running().start_robot(robot_id(robot))?;
        let back = heartbeat_of(&mut observer, robot, Duration::from_secs(20), |h| {
            h.incarnation != held.incarnation
        })?;
        assert_eq!(
            (back.memory_digest, back.learned_seq),
            (held.memory_digest, held.learned_seq),
            "cycle {cycle}: the restarted robot holds what it held before the kill"
        );
        learned.push(held.learned_seq);
        signal_world(&mut swarm, Signal::SIGCONT)?;
        // let it learn some more in between
        let now = observer.latest().map_or(0, |s| s.tick);
        observer.wait_for_tick(now + 300, Duration::from_secs(60))?;
    }
    drop(observer);
    swarm.finish(Duration::from_secs(2))?;
    assert!(
        learned.windows(2).all(|w| w[0] <= w[1]) && learned[19] > learned[0],
        "it kept learning across the restarts: {learned:?}"
    );
    Ok(())
}

/// Waits up to 10 s for the swarm's stale files to be cleaned; returns those left.
fn stale_after_cleaning(swarm: &TestSwarm) -> anyhow::Result<Vec<std::path::PathBuf>> {
    let end = Instant::now() + Duration::from_secs(10);
    loop {
        let stale = swarm.namespace().stale_files()?;
        if stale.is_empty() || Instant::now() > end {
            return Ok(stale);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn a_hundred_kill_and_restart_cycles_leave_no_stale_shared_memory() -> anyhow::Result<()> {
    let mut swarm = TestSwarm::start("hundred", LOCKSTEP)?;
    let mut observer = swarm.observer()?;
    settled(&mut observer, 3)?;
    assert_eq!(
        stale_after_cleaning(&swarm)?,
        Vec::<std::path::PathBuf>::new()
    );

    // the check sees a dead robot's files while the world (the cleaner) is stopped
    signal_world(&mut swarm, Signal::SIGSTOP)?;
    swarm.running().kill_robot(robot_id(1))?;
    let seen = swarm.namespace().stale_files()?;
    signal_world(&mut swarm, Signal::SIGCONT)?;
    assert!(!seen.is_empty(), "a killed robot left nothing to clean?");
    swarm.running().start_robot(robot_id(1))?;

    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut incarnation: BTreeMap<u16, u64> = BTreeMap::new();
    for cycle in 0..100 {
        let robot = rng.random_range(1..=3u16);
        swarm.running().kill_robot(robot_id(robot))?;
        swarm.running().start_robot(robot_id(robot))?;
        let old = incarnation.get(&robot).copied();
        let up = heartbeat_of(&mut observer, robot, Duration::from_secs(20), |h| {
            Some(h.incarnation) != old
        })
        .with_context(|| format!("cycle {cycle}: {}", swarm.logs()))?;
        incarnation.insert(robot, up.incarnation);
        std::thread::sleep(Duration::from_millis(rng.random_range(0..30)));
        observer.broadcasts();
    }
    // everyone back in the roster, and the dead cleaned
    settled(&mut observer, 3).with_context(|| swarm.logs())?;
    let stale = stale_after_cleaning(&swarm)?;
    let dead: Vec<_> = swarm
        .namespace()
        .nodes()?
        .into_iter()
        .filter(|n| !n.alive)
        .collect();
    let logs = swarm.logs();
    drop(observer);
    swarm.finish(Duration::from_secs(2))?;
    assert!(dead.is_empty(), "dead nodes left: {dead:?}");
    assert!(stale.is_empty(), "stale files: {stale:#?}");
    assert!(
        !logs.contains("ExceedsMax") && !logs.contains("corrupt"),
        "{logs}"
    );
    assert!(
        swarm.namespace().files().is_empty(),
        "{:?}",
        swarm.namespace().files()
    );
    Ok(())
}

/// A swarm's state directory with what three killed robots had journaled.
fn journaled_state(tag: &str) -> anyhow::Result<(TestSwarm, std::path::PathBuf)> {
    let mut swarm = TestSwarm::start(tag, LOCKSTEP)?;
    let mut observer = swarm.observer()?;
    observer.wait_for_tick(1500, Duration::from_secs(60))?;
    drop(observer);
    // killed, not stopped: a clean end would compact the journal into a snapshot
    for r in 1..=3 {
        swarm.running().kill_robot(robot_id(r))?;
    }
    swarm.finish(Duration::from_secs(2))?;
    let state = swarm.state_dir();
    Ok((swarm, state))
}

/// Where record `index` (from 0) of robot `robot`'s journal lies in the file.
fn record_span(state: &Path, robot: u16, index: usize) -> anyhow::Result<std::ops::Range<usize>> {
    let bytes = std::fs::read(robot_dir(state, RobotId::new(robot)?).join("journal.bin"))?;
    let (records, _) = journal_records(&bytes);
    records
        .get(index)
        .map(|(span, _)| span.clone())
        .with_context(|| format!("the journal holds {} records", records.len()))
}

#[test]
fn a_byte_flipped_in_the_middle_of_a_journal_costs_that_record_alone() -> anyhow::Result<()> {
    let (first, state) = journaled_state("flipped")?;
    let whole = restore(&state, RobotId::new(1)?)?;
    assert!(whole.replayed >= 5, "too little journaled: {whole:?}");
    let journal = robot_dir(&state, RobotId::new(1)?).join("journal.bin");
    let mut bytes = std::fs::read(&journal)?;
    let middle = record_span(&state, 1, whole.replayed / 2)?;
    let at = middle.start + middle.len() / 2;
    bytes[at] ^= 0x40;
    std::fs::write(&journal, &bytes)?;
    let damaged = restore(&state, RobotId::new(1)?)?;
    assert_eq!(
        damaged.replayed,
        whole.replayed - 1,
        "one record less, and no more"
    );
    assert_eq!(damaged.seq, whole.seq, "the records after it are all kept");
    let mut swarm = TestSwarm::start_in_state("flipped-again", LOCKSTEP, &state)?;
    let mut observer = swarm.observer()?;
    let h = heartbeat_of(&mut observer, 1, Duration::from_secs(30), |_| true)?;
    drop(observer);
    let log = swarm.log("robot-1");
    swarm.finish(Duration::from_secs(2))?;
    let warning = format!(
        "{} bytes at offset {} are damaged",
        middle.len(),
        middle.start
    );
    assert!(log.contains(&warning), "no warning naming where:\n{log}");
    assert!(log.contains("intact records after them are kept"), "{log}");
    let aside =
        robot_dir(&state, RobotId::new(1)?).join(format!("journal.damaged-{}.bin", middle.start));
    assert_eq!(
        std::fs::read(&aside)?.len(),
        middle.len(),
        "the damaged bytes are kept aside"
    );
    assert!(h.learned_seq >= whole.seq, "{h:?}");
    // what it learned next is numbered above everything it ever used
    let after = restore(&state, RobotId::new(1)?)?;
    assert!(after.damage.is_empty(), "{:?}", after.damage);
    assert!(
        after.next_seq > whole.next_seq.max(whole.seq + 1),
        "{after:?}"
    );
    drop(first);
    Ok(())
}

#[test]
fn an_empty_journal_beside_a_good_snapshot_starts_from_the_snapshot() -> anyhow::Result<()> {
    let mut swarm = TestSwarm::start("empty-journal", LOCKSTEP)?;
    let mut observer = swarm.observer()?;
    observer.wait_for_tick(600, Duration::from_secs(60))?;
    drop(observer);
    // a clean end compacts: the snapshot holds everything
    swarm.finish(Duration::from_secs(2))?;
    let state = swarm.state_dir();
    let kept = restore(&state, RobotId::new(2)?)?;
    assert!(!kept.memory.is_void() && kept.snapshot_seq > 0, "{kept:?}");
    std::fs::write(robot_dir(&state, RobotId::new(2)?).join("journal.bin"), b"")?;
    let mut again = TestSwarm::start_in_state("empty-again", LOCKSTEP, &state)?;
    let mut observer = again.observer()?;
    let h = heartbeat_of(&mut observer, 2, Duration::from_secs(30), |_| true)?;
    drop(observer);
    let log = again.log("robot-2");
    again.finish(Duration::from_secs(2))?;
    assert_eq!(
        h.memory_digest,
        memory_digest(&kept.memory),
        "it started from the snapshot"
    );
    assert!(log.contains("the journal is empty"), "no warning:\n{log}");
    Ok(())
}

#[test]
fn robots_killed_in_their_first_moments_are_taken_back_and_the_swarm_decides() -> anyhow::Result<()>
{
    let policy = supervisor::supervise::RespawnPolicy::default();
    // from before a robot has opened anything, through the opening of its services, to its
    // first rounds
    let instants = [0u64, 5, 15, 30, 50, 75, 100, 150, 200];
    for (robot, after_ms) in (1..=3u16).cycle().zip(instants) {
        let mut swarm = TestSwarm::start(&format!("early-{robot}"), REALTIME)?;
        let started = Instant::now();
        std::thread::sleep(Duration::from_millis(after_ms).saturating_sub(started.elapsed()));
        // killed as from outside: the supervisor finds the death and restarts it
        let pid = swarm
            .running()
            .robot_pid(robot_id(robot))
            .context("a running robot")?;
        kill(Pid::from_raw(pid as i32), Signal::SIGKILL)?;
        let mut observer = swarm.observer()?;
        let end = Instant::now() + Duration::from_secs(20);
        let mut full = 0;
        while Instant::now() < end && full < 10 {
            swarm.running().supervise(&policy);
            full += observer
                .broadcasts()
                .iter()
                .filter(|b| b.kind == 0 && b.count == 3 && b.roster_in_use().len() == 3)
                .count();
            std::thread::sleep(Duration::from_millis(5));
        }
        let logs = swarm.logs();
        drop(observer);
        swarm.finish(Duration::from_secs(2))?;
        assert!(
            full >= 10,
            "robot {robot} killed {after_ms} ms after the start: {full} rounds of all three\n{logs}"
        );
    }
    Ok(())
}

#[test]
fn a_lockstep_run_from_kept_memory_gives_the_same_recording_twice() -> anyhow::Result<()> {
    let overlay = "[swarm]\nduration = 8.0\nanswer_deadline_ms = 30000\n";
    let mut first = TestSwarm::start("kept", overlay)?;
    first.wait_world(Duration::from_secs(120))?;
    first.finish(Duration::from_secs(2))?;
    let copy = |to: &str| -> anyhow::Result<std::path::PathBuf> {
        let dir = first.dir().join(to);
        for r in 1..=3 {
            let (from, into) = (
                robot_dir(&first.state_dir(), RobotId::new(r)?),
                robot_dir(&dir, RobotId::new(r)?),
            );
            std::fs::create_dir_all(&into)?;
            for f in std::fs::read_dir(&from)? {
                let f = f?;
                std::fs::copy(f.path(), into.join(f.file_name()))?;
            }
        }
        Ok(dir)
    };
    let (a, b) = (copy("state-a")?, copy("state-b")?);
    let mut recordings = Vec::new();
    for (tag, state) in [("kept-a", &a), ("kept-b", &b)] {
        let mut swarm = TestSwarm::start_in_state(tag, overlay, state)?;
        swarm.wait_world(Duration::from_secs(120))?;
        recordings.push(swarm.recording_bytes()?);
        swarm.finish(Duration::from_secs(2))?;
    }
    assert!(
        !restore(&a, RobotId::new(1)?)?.memory.is_void(),
        "the runs started from kept memory"
    );
    assert!(
        recordings[0] == recordings[1],
        "two runs from one kept memory differ"
    );
    Ok(())
}

fn robot_with_state(swarm: &str, state: &Path) -> anyhow::Result<std::process::Output> {
    Ok(program("robot-proc")?
        .args(["--swarm", swarm, "--id", "1", "--state-dir"])
        .arg(state)
        .output()?)
}

fn one_line(out: &std::process::Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).trim().to_string();
    assert!(!out.status.success(), "it started: {err}");
    assert_eq!(err.lines().count(), 1, "one line, got: {err}");
    err
}

#[test]
fn bad_state_is_refused_clearly_and_left_as_it_was() -> anyhow::Result<()> {
    let scratch = swarm_tests::Scratch::new("bad-state")?;
    let swarm = swarm_tests::unique_swarm_id("bad-state");
    let namespace = ipc_types::Namespace::new(&swarm)?;

    // a state directory that is a file
    let file = scratch.path().join("not-a-dir");
    std::fs::write(&file, b"x")?;
    let err = one_line(&robot_with_state(&swarm, &file)?);
    assert!(
        err.contains("cannot use the state directory") && err.contains("not-a-dir"),
        "{err}"
    );

    // another robot's journal, and one of another version
    let state = scratch.path().join("state");
    let (mut j, _) = Journal::open(&state, RobotId::new(2)?, 1000)?;
    j.append(&[robot_mind::memory::Learned::LightExperience { p_exp_light: 0.5 }])?;
    drop(j);
    std::fs::create_dir_all(robot_mind::persist::robot_dir(&state, RobotId::new(1)?))?;
    let foreign = robot_mind::persist::robot_dir(&state, RobotId::new(1)?).join("journal.bin");
    let original = std::fs::read(
        robot_mind::persist::robot_dir(&state, RobotId::new(2)?).join("journal.bin"),
    )?;
    std::fs::write(&foreign, &original)?;
    let err = one_line(&robot_with_state(&swarm, &state)?);
    assert!(err.contains("belongs to robot 2, not to robot 1"), "{err}");
    assert_eq!(
        std::fs::read(&foreign)?,
        original,
        "the journal was changed"
    );

    let mut other_version = original.clone();
    other_version[8] = 0x7f;
    other_version[12] = 1;
    std::fs::write(&foreign, &other_version)?;
    let err = one_line(&robot_with_state(&swarm, &state)?);
    assert!(
        err.contains("journal.bin") && err.contains("is of format 127"),
        "{err}"
    );
    assert_eq!(std::fs::read(&foreign)?, other_version);

    // nothing of the swarm's shared memory was made
    let left: Vec<_> = namespace
        .files()
        .into_iter()
        .filter(|f| !f.is_dir())
        .collect();
    namespace.remove_files()?;
    assert!(left.is_empty(), "{left:?}");
    Ok(())
}
