//! The group protocol over real processes: the relay, the pivot's broadcast, group decisions,
//! the formation.

use std::collections::BTreeMap;
use std::time::Duration;

use anyhow::Context;
use formation::Epoch;
use ipc_types::messages::{PROTOCOL_VERSION, RelayFrame};
use paper_figures::figures::FigureData;
use simulator::sim::{Simulation, simulate_to_file};
use supervisor::analysis::{epochs, slot_errors, ticks};
use swarm_config::SwarmConfig;
use swarm_tests::TestSwarm;
use world_engine::recording::Record;

/// Generous enough that no healthy robot ever misses one, however loaded the machine.
const PATIENT: &str = "answer_deadline_ms = 30000\n";
const PATIENT_RELAY: &str = "[formation]\nrelay_timeout_ms = 30000\n";

fn run(tag: &str, overlay: &str) -> anyhow::Result<(TestSwarm, Vec<Record>)> {
    let mut swarm = TestSwarm::start(tag, overlay)?;
    swarm.wait_world(Duration::from_secs(300))?;
    let records = swarm.recording()?;
    Ok((swarm, records))
}

#[test]
fn processes_give_the_simulations_recording_byte_for_byte() -> anyhow::Result<()> {
    let overlay = format!("[swarm]\nduration = 20.0\nseed = 5\n{PATIENT}{PATIENT_RELAY}");
    let (mut swarm, _) = run("equiv", &overlay)?;
    let processes = swarm.recording_bytes()?;
    let simulated = swarm.dir().join("simulated.bin");
    simulate_to_file(swarm.config(), &simulated)?;
    let simulation = std::fs::read(&simulated)?;
    swarm.finish(Duration::from_secs(2))?;
    assert_eq!(
        processes.len(),
        simulation.len(),
        "recordings differ in length"
    );
    assert!(processes == simulation, "the recordings differ");
    Ok(())
}

#[test]
fn every_member_applies_each_round_at_its_tick_with_the_same_gains() -> anyhow::Result<()> {
    let overlay = format!("[swarm]\nduration = 30.0\n{PATIENT}{PATIENT_RELAY}");
    let (mut swarm, records) = run("rounds", &overlay)?;
    swarm.finish(Duration::from_secs(2))?;
    let mut rounds = 0;
    for t in ticks(&records).filter(|t| t.tick % 5 == 0) {
        assert_eq!(t.actuations.len(), 3, "tick {}", t.tick);
        assert!(
            t.actuations.iter().all(|a| a.round == t.tick / 5),
            "tick {}",
            t.tick
        );
        // the reflex drives with innate gains; everyone else with the group's
        let steered: Vec<_> = t.actuations.iter().filter(|a| a.activity != 3).collect();
        if let Some(first) = steered.first() {
            assert!(
                steered.iter().all(|a| a.kp == first.kp && a.kd == first.kd),
                "tick {}: {steered:?}",
                t.tick
            );
        }
        let verdict = t.actuations[0].group_verdict;
        assert!(
            t.actuations.iter().all(|a| a.group_verdict == verdict),
            "tick {}",
            t.tick
        );
        rounds += 1;
    }
    assert_eq!(rounds, 600);
    Ok(())
}

#[test]
fn group_gains_are_the_exact_mean_of_what_the_members_sent_along_the_roster() -> anyhow::Result<()>
{
    let overlay = format!("[swarm]\nduration = 0.0\n{PATIENT}{PATIENT_RELAY}");
    let mut swarm = TestSwarm::start("mean", &overlay)?;
    let mut observer = swarm.observer()?;
    observer.wait_for_tick(100, Duration::from_secs(60))?;
    let mut seen = Vec::new();
    while seen.len() < 50 {
        seen.extend(observer.broadcasts());
        std::thread::sleep(Duration::from_millis(5));
    }
    drop(observer);
    swarm.finish(Duration::from_secs(2))?;
    for b in &seen {
        let members = &b.contributions[..usize::from(b.count)];
        assert_eq!(members.len(), 3);
        let n = members.len() as f64;
        assert_eq!(
            b.kp_g,
            members.iter().map(|c| c.kp).sum::<f64>() / n,
            "{b:?}"
        );
        assert_eq!(
            b.kd_g,
            members.iter().map(|c| c.kd).sum::<f64>() / n,
            "{b:?}"
        );
        // the roster: followers by id, the pivot last; the stamps follow the relay
        assert_eq!(&b.roster[..3], &[1, 2, 3]);
        let mut by_stamp: Vec<_> = members.iter().collect();
        by_stamp.sort_by_key(|c| c.stamp_ns);
        let order: Vec<u16> = by_stamp.iter().map(|c| c.robot_id).collect();
        assert_eq!(order, vec![1, 2, 3], "the relay ran {order:?}");
        assert!(b.sent_ns >= by_stamp[2].stamp_ns);
    }
    Ok(())
}

#[test]
fn when_the_light_moves_the_lead_changes_after_the_dwell_and_the_relay_reorders()
-> anyhow::Result<()> {
    let base = format!(
        "obstacles = []\n[swarm]\nduration = 40.0\n{PATIENT}[calls]\nfirst = 1000.0\n{PATIENT_RELAY}"
    );
    let config = SwarmConfig::from_toml(&base, "test")?;
    // where will robot 1, a follower, be at 20 s? the simulation knows: it is the processes' run
    let moved_at = 20.0;
    let mut sim = Simulation::new(&config);
    while sim.runner().world().time() < moved_at - 1e-9 {
        sim.tick();
    }
    let r1 = sim.runner().world().bodies()[0].state;
    let (x, y) = (r1.x.clamp(0.5, 9.5), r1.y.clamp(0.5, 9.5));
    // the light lands on robot 1; light_moves is a top-level key, so it goes before the tables
    let overlay =
        format!("light_moves = [{{ at = {moved_at}, light = 0, x = {x}, y = {y} }}]\n{base}");
    let (mut swarm, records) = run("lead", &overlay)?;
    swarm.finish(Duration::from_secs(2))?;
    let changes = epochs(&records);
    let first = Epoch::from_wire(ticks(&records).next().context("ticks")?.actuations[0].epoch)
        .context("an epoch")?;
    assert_eq!(first.pivot.get(), 3, "robot 3 leads at first");
    let (tick, epoch) = changes
        .iter()
        .copied()
        .find(|(_, e)| e.pivot.get() == 1)
        .with_context(|| format!("robot 1 never led: {changes:?}"))?;
    let when = tick as f64 / 100.0;
    let dwell = swarm.config().formation.lead_dwell;
    assert!(
        when >= moved_at + dwell - 0.06 && when <= moved_at + dwell + 1.0,
        "robot 1 took the lead at {when} s; the light moved at {moved_at} s, dwell {dwell} s"
    );
    assert_eq!(epoch.number, first.number + 1, "one new epoch: {changes:?}");
    // after the change the roster is 2 -> 3 -> 1: followers by id, the new pivot last
    let after: Vec<_> = ticks(&records)
        .filter(|t| t.tick > tick + 10)
        .take(1)
        .collect();
    for a in &after[0].actuations {
        let role = if a.robot == 1 { 2 } else { 1 };
        assert_eq!(
            a.role, role,
            "robot {} in {:?}",
            a.robot, after[0].actuations
        );
    }
    Ok(())
}

/// A trek toward a light too far to reach in a minute: nothing in the way, no call, no change
/// of lead. Holding slots is a property of a formation on the move.
const TREK: &str = r#"
obstacles = []
[swarm]
duration = 60.0
answer_deadline_ms = 30000
[arena]
width = 20.0
height = 20.0
[[lights]]
x = 18.0
y = 18.0
intensity = 1.0
d0 = 1.0
[home]
x = 2.0
y = 2.0
[calls]
first = 1000.0
[energy]
initial = 0.4
[decision]
mood_weight = 1.0
[formation]
relay_timeout_ms = 30000
"#;

#[test]
fn after_settling_every_follower_holds_its_slot_for_the_rest_of_a_minute() -> anyhow::Result<()> {
    let (mut swarm, records) = run("slots", TREK)?;
    swarm.finish(Duration::from_secs(2))?;
    let c = swarm.config();
    let settled: Vec<_> = slot_errors(&records, c.formation.spacing)
        .into_iter()
        .filter(|s| s.time >= 20.0)
        .collect();
    assert!(settled.len() > 2 * 3900, "{} samples", settled.len());
    let worst = settled.iter().fold(0.0, |m: f64, s| m.max(s.error));
    assert!(
        worst <= c.formation.slot_tolerance,
        "worst slot error {worst} m after 20 s (tolerance {})",
        c.formation.slot_tolerance
    );
    Ok(())
}

#[test]
fn the_group_learns_to_answer_calls_and_the_formation_goes_home_together() -> anyhow::Result<()> {
    // hungry robots (the light hardly feeds, meals at home are small), a call every 10 s
    let overlay = format!(
        "obstacles = []\n[swarm]\nduration = 700.0\nseed = 10\n{PATIENT}[energy]\ninitial = 0.3\nfeed_rate = 0.001\nhome_meal = 0.05\n[calls]\nfirst = 5.0\nperiod = 10.0\nwindow = 9.0\n{PATIENT_RELAY}"
    );
    let (mut swarm, records) = run("answer", &overlay)?;
    swarm.finish(Duration::from_secs(2))?;
    // the group's verdict on each call, and when each robot first answered it
    let mut verdicts: BTreeMap<u32, (bool, f64)> = BTreeMap::new();
    let mut answered: BTreeMap<u32, BTreeMap<u16, u64>> = BTreeMap::new();
    for t in ticks(&records) {
        for a in &t.actuations {
            if let Some((call, respond, p)) = a.group_verdict {
                verdicts.entry(call).or_insert((respond, p));
            }
            if a.answering_call != 0 {
                answered
                    .entry(a.answering_call)
                    .or_default()
                    .entry(a.robot)
                    .or_insert(t.tick);
            }
        }
    }
    let early: Vec<f64> = verdicts.values().take(10).map(|v| v.1).collect();
    assert!(
        early.iter().sum::<f64>() / 10.0 < 0.5,
        "the group starts reluctant: {early:?}"
    );
    let reached = verdicts.iter().find(|(_, v)| v.1 >= 1.0).map(|(c, _)| *c);
    assert!(reached.is_some(), "P_rsp never reached 1: {verdicts:?}");
    let responded: Vec<u32> = verdicts
        .iter()
        .filter(|(_, v)| v.0)
        .map(|(c, _)| *c)
        .collect();
    assert!(responded.len() >= 10, "the group answered {responded:?}");
    // together: while the call is open, every member heads home (for this call, or still for
    // the last one when calls come faster than the trips); a member whose reflex holds the
    // motors when the verdict comes follows once the escape is over
    let all: Vec<_> = ticks(&records).collect();
    let open_ticks = (swarm.config().calls.window * swarm.config().swarm.control_hz) as usize;
    for call in &responded {
        let at = all
            .iter()
            .position(|t| {
                t.actuations
                    .iter()
                    .any(|a| a.group_verdict.is_some_and(|v| v.0 == *call))
            })
            .with_context(|| format!("no tick applied call {call}"))?;
        let window = &all[at..(at + open_ticks).min(all.len())];
        for robot in 1..=3u16 {
            let homing = window.iter().any(|t| {
                t.actuations
                    .iter()
                    .any(|a| a.robot == robot && a.answering_call != 0 && a.answering_call <= *call)
            });
            assert!(homing, "robot {robot} did not head home for call {call}");
        }
        let by_robot = answered
            .get(call)
            .with_context(|| format!("nobody answered call {call}"))?;
        assert!(!by_robot.is_empty());
    }
    Ok(())
}

#[test]
fn figures_drawn_from_a_run_look_like_the_papers() -> anyhow::Result<()> {
    // a hungry formation circling a light in the open revisits the places around it
    let overlay = format!(
        "obstacles = []\n[swarm]\nduration = 600.0\n{PATIENT}[[lights]]\nx = 5.0\ny = 5.0\nintensity = 1.0\nd0 = 1.0\n[home]\nx = 3.0\ny = 3.0\n[energy]\ninitial = 0.3\nfeed_rate = 0.001\n[calls]\nfirst = 100000.0\n{PATIENT_RELAY}"
    );
    let (mut swarm, records) = run("figrun", &overlay)?;
    swarm.finish(Duration::from_secs(2))?;
    let (data, _) = FigureData::from_run(swarm.config(), &records)?;
    let fluctuation = |s: &str| paper_figures::figures::step_fluctuation(&data.gains, s, 40, false);
    for r in ["robot1", "robot2", "robot3"] {
        assert!(
            fluctuation("group") < fluctuation(r),
            "the group's kp fluctuates {} against {r}'s {}",
            fluctuation("group"),
            fluctuation(r)
        );
    }
    let settling: Vec<f64> = data
        .responses
        .iter()
        .filter_map(|r| r.settling_time)
        .collect();
    assert_eq!(settling.len(), 4);
    assert!(
        settling.windows(2).all(|w| w[1] < w[0]),
        "settling times {settling:?}"
    );
    // and the program draws them beside the model's
    let out = swarm.dir().join("figures");
    let done = swarm_tests::program("swarm")?
        .arg("figures")
        .arg("--from-run")
        .arg(swarm.dir())
        .arg("--out")
        .arg(&out)
        .output()?;
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    for f in [
        "fig3_gains.png",
        "fig4_heading.png",
        "run_fig3_gains.png",
        "run_fig4_heading.png",
        "run_fig3_gains.csv",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    Ok(())
}

#[test]
fn foreign_group_messages_are_dropped_counted_and_change_nothing() -> anyhow::Result<()> {
    let overlay = format!("[swarm]\nduration = 30.0\nseed = 3\n{PATIENT}{PATIENT_RELAY}");
    let mut swarm = TestSwarm::start("foreign", &overlay)?;
    let mut observer = swarm.observer()?;
    observer.wait_for_tick(200, Duration::from_secs(60))?;
    let epoch = Epoch {
        number: 1,
        pivot: formation::RobotId::new(3)?,
    };
    // a relay naming a robot the swarm does not have
    let mut unknown = RelayFrame {
        protocol: PROTOCOL_VERSION,
        from: 1,
        to: 2,
        count: 1,
        epoch: epoch.to_wire(),
        round: 10_000,
        tick: 50_000,
        ..RelayFrame::default()
    };
    unknown.contributions[0].robot_id = 99;
    unknown.contributions[0].kp = 3.0;
    unknown.contributions[0].kd = 1.0;
    observer.send_relay(2, unknown)?;
    // a relay of an epoch that is over
    let mut old = unknown;
    old.epoch = Epoch {
        number: 0,
        pivot: formation::RobotId::new(3)?,
    }
    .to_wire();
    old.contributions[0].robot_id = 1;
    observer.send_relay(2, old)?;
    // a broadcast from the pivot's name with a gain that is not a number
    let mut broadcast = *observer
        .broadcasts()
        .last()
        .context("a broadcast to copy")?;
    broadcast.kd_g = f64::NAN;
    broadcast.round += 1_000_000;
    observer.send_broadcast(broadcast, 3)?;
    // the robots count what they dropped in their heartbeats
    let mut dropped = BTreeMap::new();
    let until = std::time::Instant::now() + Duration::from_secs(20);
    let counted =
        |d: &BTreeMap<u16, u32>, robot, least| d.get(&robot).copied().unwrap_or(0) >= least;
    while std::time::Instant::now() < until
        && !(counted(&dropped, 2, 3) && counted(&dropped, 1, 1) && counted(&dropped, 3, 1))
    {
        for h in observer.heartbeats() {
            dropped.insert(h.robot_id, h.dropped);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // robot 2 got both relays and the broadcast; the others the broadcast
    assert!(counted(&dropped, 2, 3), "robot 2 dropped {dropped:?}");
    assert!(
        counted(&dropped, 1, 1) && counted(&dropped, 3, 1),
        "{dropped:?}"
    );
    drop(observer);
    swarm.wait_world(Duration::from_secs(120))?;
    let bytes = swarm.recording_bytes()?;
    let clean = swarm.dir().join("clean.bin");
    simulate_to_file(swarm.config(), &clean)?;
    swarm.finish(Duration::from_secs(2))?;
    assert!(
        bytes == std::fs::read(&clean)?,
        "the foreign messages changed the run"
    );
    Ok(())
}

#[test]
fn a_lone_robot_has_no_relay_and_decides_alone() -> anyhow::Result<()> {
    let overlay = format!(
        "[swarm]\nrobots = 1\nduration = 20.0\n{PATIENT}[energy]\ninitial = 0.5\n[calls]\nfirst = 5.0\n"
    );
    let (mut swarm, records) = run("alone", &overlay)?;
    swarm.finish(Duration::from_secs(2))?;
    let mut decided = false;
    for t in ticks(&records) {
        let a = &t.actuations[0];
        assert_eq!(
            (a.role, a.epoch, a.round),
            (0, 0, 0),
            "tick {}: {a:?}",
            t.tick
        );
        assert_eq!(a.group_verdict, None);
        decided |= a.p_rsp.is_some();
    }
    assert!(decided, "the robot never decided on the call by eq. 4");
    Ok(())
}

#[test]
fn sixteen_robots_complete_every_round_in_a_wedge() -> anyhow::Result<()> {
    // sixteen robots and a world on two cores: a robot starved past the 300 ms heartbeat
    // deadline would be dropped from the roster, which is not what this test is about
    let overlay = format!(
        "[swarm]\nrobots = 16\nduration = 10.0\n{PATIENT}{PATIENT_RELAY}[liveness]\ndeadline_ms = 30000\n"
    );
    let (mut swarm, records) = run("wedge", &overlay)?;
    swarm.finish(Duration::from_secs(2))?;
    let mut rounds = 0;
    for t in ticks(&records).filter(|t| t.tick % 5 == 0) {
        assert_eq!(t.actuations.len(), 16, "tick {}", t.tick);
        assert!(
            t.actuations.iter().all(|a| a.round == t.tick / 5),
            "tick {}: (robot, epoch, round) {:?}",
            t.tick,
            t.actuations
                .iter()
                .map(|a| (a.robot, a.epoch, a.round))
                .collect::<Vec<_>>()
        );
        let pivots: Vec<u16> = t
            .actuations
            .iter()
            .filter(|a| a.role == 2)
            .map(|a| a.robot)
            .collect();
        assert_eq!(pivots.len(), 1, "tick {}: pivots {pivots:?}", t.tick);
        rounds += 1;
    }
    assert_eq!(rounds, 200);
    Ok(())
}
