//! The swarm as real processes: a world and robots over iceoryx2, each test in its own
//! namespace, every process and shared-memory file gone at the end.

use formation::RobotId;
use std::time::Duration;
use supervisor::run_dir::RunDir;

use anyhow::Context;
use nix::sys::signal::Signal;
use sha2::{Digest, Sha256};
use swarm_tests::{Scratch, TestSwarm, process_exists, program, robot_id};
use world_engine::recording::Record;
use world_engine::stats::RunStats;

/// Robots that start hungry about 2 m from the light, with nothing in the way.
const NEAR_THE_LIGHT: &str = r#"
obstacles = []
[swarm]
duration = 30.0
answer_deadline_ms = 20000
[energy]
initial = 0.55
[home]
x = 6.5
y = 5.5
"#;

fn ticks(records: &[Record]) -> Vec<&world_engine::recording::TickRecord> {
    records
        .iter()
        .filter_map(|r| match r {
            Record::Tick(t) => Some(t),
            _ => None,
        })
        .collect()
}

#[test]
fn robots_move_sense_light_get_fed_and_learn() -> anyhow::Result<()> {
    let mut swarm = TestSwarm::start("learn", NEAR_THE_LIGHT)?;
    swarm.wait_world(Duration::from_secs(120))?;
    let records = swarm.recording()?;
    let summary = RunStats::of_records(&records).context("a header")?;
    assert_eq!(summary.ticks, 3000, "30 s at 100 Hz");
    assert!(matches!(
        records.last(),
        Some(Record::End { ticks: 3000, .. })
    ));
    let ticks = ticks(&records);
    for r in &summary.robots {
        assert!(
            r.distance > 1.0,
            "robot {} moved only {} m",
            r.robot,
            r.distance
        );
        let brightest = ticks
            .iter()
            .flat_map(|t| t.frames.iter().filter(|f| f.robot == r.robot))
            .map(|f| 0.5 * (f.light_left + f.light_right))
            .fold(0.0, f64::max);
        assert!(brightest > 0.5, "robot {} saw at most {brightest}", r.robot);
        assert!(
            r.light_feedings >= 1,
            "robot {} was never fed: {r:?}",
            r.robot
        );
        assert!(
            r.p_exp_light >= 1.0,
            "robot {} did not learn: {r:?}",
            r.robot
        );
    }
    // every robot answered every tick, and the world timed every tick from frame to answer
    assert!(
        ticks
            .iter()
            .all(|t| t.actuations.len() == 3 && t.frames.len() == 3)
    );
    let report = RunDir::at(swarm.dir())
        .read_world_report()
        .context("the world's report")?;
    let timed = report.sense_to_act.context("sense to act timed")?;
    assert_eq!((timed.answered_ticks, timed.unanswered_ticks), (3000, 0));
    let endings = swarm.finish(Duration::from_secs(2))?;
    assert!(endings.iter().all(|e| e.code == Some(0)), "{endings:?}");
    Ok(())
}

#[test]
fn every_process_exits_0_within_a_second_of_sigterm() -> anyhow::Result<()> {
    let mut swarm = TestSwarm::start("sigterm", "[swarm]\nduration = 0.0\n")?;
    {
        let mut observer = swarm.observer()?;
        observer.wait_for_tick(300, Duration::from_secs(60))?;
    }
    let endings = swarm.finish(Duration::from_secs(5))?;
    assert_eq!(endings.len(), 4, "{endings:?}");
    for e in &endings {
        // on failure, say how every process ended and what the offending one last logged
        let why = || {
            let log = swarm.log(&e.process);
            let lines: Vec<&str> = log.lines().collect();
            let tail = lines[lines.len().saturating_sub(15)..].join("\n");
            format!("{endings:?}\n--- {} log:\n{tail}", e.process)
        };
        assert_eq!(
            e.code,
            Some(0),
            "{} exited with {:?}: {}",
            e.process,
            e.code,
            why()
        );
        assert!(!e.forced, "{} had to be killed: {}", e.process, why());
        assert!(
            e.took < Duration::from_secs(1),
            "{} took {:?}: {}",
            e.process,
            e.took,
            why()
        );
    }
    Ok(())
}

#[test]
fn nothing_is_left_behind_after_a_run() -> anyhow::Result<()> {
    let mut swarm = TestSwarm::start("clean", "[swarm]\nduration = 2.0\n")?;
    let ns = swarm.namespace().clone();
    let pids: Vec<u32> = std::iter::once(swarm.running().world_pid())
        .chain((1..=3).map(|id| swarm.running().robot_pid(robot_id(id))))
        .flatten()
        .collect();
    assert_eq!(pids.len(), 4);
    swarm.wait_world(Duration::from_secs(60))?;
    assert!(!ns.files().is_empty(), "a running swarm has files");
    swarm.finish(Duration::from_secs(2))?;
    drop(swarm);
    assert_eq!(ns.files(), Vec::<std::path::PathBuf>::new());
    for pid in pids {
        assert!(!process_exists(pid), "process {pid} is still there");
    }
    Ok(())
}

#[test]
fn nothing_is_left_behind_when_a_test_fails() -> anyhow::Result<()> {
    let seen = std::sync::Mutex::new(None);
    let outcome = std::panic::catch_unwind(|| {
        let mut swarm = TestSwarm::start("panic", "[swarm]\nduration = 0.0\n").unwrap();
        let pids: Vec<u32> = (1..=3)
            .filter_map(|id| swarm.running().robot_pid(robot_id(id)))
            .collect();
        *seen.lock().unwrap() = Some((swarm.namespace().clone(), pids));
        let mut observer = swarm.observer().unwrap();
        observer.wait_for_tick(50, Duration::from_secs(60)).unwrap();
        drop(observer);
        panic!("a failing assertion, with the swarm running");
    });
    assert!(outcome.is_err());
    let (ns, pids) = seen.into_inner().unwrap().context("the swarm started")?;
    assert_eq!(ns.files(), Vec::<std::path::PathBuf>::new());
    for pid in pids {
        assert!(!process_exists(pid), "process {pid} is still there");
    }
    Ok(())
}

fn run_and_hash(tag: &str, overlay: &str) -> anyhow::Result<(String, Vec<Record>)> {
    let mut swarm = TestSwarm::start(tag, overlay)?;
    swarm.wait_world(Duration::from_secs(120))?;
    let bytes = swarm.recording_bytes()?;
    let records = swarm.recording()?;
    swarm.finish(Duration::from_secs(2))?;
    let hash = Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    Ok((hash, records))
}

const DETERMINISM: &str = "[swarm]\nduration = 20.0\nanswer_deadline_ms = 20000\n";

#[test]
fn one_seed_gives_byte_identical_recordings_and_another_seed_does_not() -> anyhow::Result<()> {
    let (a, records) = run_and_hash("det-a", &format!("{DETERMINISM}seed = 5\n"))?;
    let (b, _) = run_and_hash("det-b", &format!("{DETERMINISM}seed = 5\n"))?;
    let (c, _) = run_and_hash("det-c", &format!("{DETERMINISM}seed = 6\n"))?;
    assert_eq!(a, b, "the same seed gave different recordings");
    assert_ne!(a, c, "different seeds gave the same recording");
    assert_eq!(ticks(&records).len(), 2000);
    Ok(())
}

#[test]
fn two_swarms_side_by_side_do_not_see_each_other() -> anyhow::Result<()> {
    let two = format!("{DETERMINISM}robots = 2\nseed = 3\n");
    let three = format!("{DETERMINISM}robots = 3\nseed = 4\n");
    // alone first, for reference
    let (alone, _) = run_and_hash("side-0", &two)?;
    // then both at once
    let mut x = TestSwarm::start("side-x", &two)?;
    let mut y = TestSwarm::start("side-y", &three)?;
    {
        let mut ox = x.observer()?;
        ox.wait_for_tick(10, Duration::from_secs(60))?;
        // y's robots are up once its world has ticked: else a listing may come before them
        let mut oy = y.observer()?;
        oy.wait_for_tick(10, Duration::from_secs(60))?;
        let x_nodes: Vec<String> = x
            .namespace()
            .nodes()?
            .into_iter()
            .filter_map(|n| n.name)
            .collect();
        let y_nodes: Vec<String> = y
            .namespace()
            .nodes()?
            .into_iter()
            .filter_map(|n| n.name)
            .collect();
        assert!(
            !x_nodes.iter().any(|n| n == "robot-3"),
            "x sees {x_nodes:?}"
        );
        assert!(y_nodes.iter().any(|n| n == "robot-3"), "y sees {y_nodes:?}");
    }
    x.wait_world(Duration::from_secs(120))?;
    y.wait_world(Duration::from_secs(120))?;
    let xr = x.recording()?;
    let yr = y.recording()?;
    let x_bytes = x.recording_bytes()?;
    x.finish(Duration::from_secs(2))?;
    y.finish(Duration::from_secs(2))?;
    let robots_in = |records: &[Record]| {
        let mut ids: Vec<u16> = ticks(records)
            .iter()
            .flat_map(|t| t.frames.iter().map(|f| f.robot))
            .collect();
        ids.sort_unstable();
        ids.dedup();
        ids
    };
    assert_eq!(robots_in(&xr), vec![1, 2]);
    assert_eq!(robots_in(&yr), vec![1, 2, 3]);
    let side_by_side: String = Sha256::digest(&x_bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    assert_eq!(
        alone, side_by_side,
        "running beside another swarm changed the run"
    );
    Ok(())
}

fn stderr_line(out: &std::process::Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).trim().to_string();
    assert_eq!(err.lines().count(), 1, "one line, got: {err}");
    err
}

#[test]
fn a_robot_id_outside_the_swarm_is_refused_and_leaves_nothing() -> anyhow::Result<()> {
    let swarm = swarm_tests::unique_swarm_id("badid");
    let out = program("robot-proc")?
        .args(["--swarm", &swarm, "--id", "5"])
        .output()?;
    assert!(!out.status.success());
    let err = stderr_line(&out);
    assert!(
        err.contains("robot id 5 is outside this swarm's 1..=3"),
        "{err}"
    );
    assert!(ipc_types::Namespace::new(&swarm)?.files().is_empty());
    Ok(())
}

#[test]
fn a_second_robot_with_a_live_robots_id_is_refused_and_the_swarm_goes_on() -> anyhow::Result<()> {
    let mut swarm = TestSwarm::start("dup", "[swarm]\nduration = 0.0\n")?;
    let mut observer = swarm.observer()?;
    let before = observer.wait_for_tick(100, Duration::from_secs(60))?;
    let first = swarm
        .running()
        .robot_pid(robot_id(2))
        .context("robot 2 runs")?;
    let config = swarm.dir().join("config.toml");
    let state = swarm.state_dir();
    let learned = robot_mind::persist::restore(&state, RobotId::new(2)?)?.seq;
    let out = program("robot-proc")?
        .args(["--swarm", swarm.namespace().id(), "--id", "2", "--config"])
        .arg(&config)
        .arg("--state-dir")
        .arg(&state)
        .output()?;
    assert!(!out.status.success());
    let err = stderr_line(&out);
    assert!(
        err.contains(&format!(
            "robot-2 is already running in swarm `{}` (pid {first})",
            swarm.namespace().id()
        )),
        "{err}"
    );
    let after = observer.wait_for_tick(before.tick + 200, Duration::from_secs(60))?;
    assert_eq!(after.robots_present, 3, "the swarm lost a robot");
    // the refused one never touched the live robot's journal
    let kept = robot_mind::persist::restore(&state, RobotId::new(2)?)?;
    assert!(kept.seq >= learned && kept.damage.is_empty(), "{kept:?}");
    assert!(
        swarm.running().robot_exited(robot_id(2)).is_none(),
        "the first robot-2 is alive"
    );
    drop(observer);
    swarm.finish(Duration::from_secs(2))?;
    Ok(())
}

#[test]
fn a_configuration_that_does_not_parse_is_one_line_and_leaves_nothing() -> anyhow::Result<()> {
    let dir = Scratch::new("badcfg-proc")?;
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[swarm\nrobots = 3\n")?;
    let swarm = swarm_tests::unique_swarm_id("badcfg");
    for (name, extra) in [("world-proc", vec![]), ("robot-proc", vec!["--id", "1"])] {
        let out = program(name)?
            .args(["--swarm", &swarm, "--config"])
            .arg(&bad)
            .args(extra)
            .output()?;
        assert!(!out.status.success(), "{name} accepted it");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.starts_with("error: ") && err.contains("is not valid TOML"),
            "{name}: {err}"
        );
        assert!(err.contains("line 1"), "{name} says where: {err}");
    }
    assert!(ipc_types::Namespace::new(&swarm)?.files().is_empty());
    Ok(())
}

#[test]
fn an_invalid_swarm_id_is_refused_clearly() -> anyhow::Result<()> {
    let out = program("world-proc")?
        .args(["--swarm", "Not/Valid"])
        .output()?;
    assert!(!out.status.success());
    let err = stderr_line(&out);
    assert!(
        err.contains("swarm id `Not/Valid` must be 1 to 16 characters"),
        "{err}"
    );
    Ok(())
}

#[test]
fn a_stopped_and_resumed_robot_is_not_mistaken_for_ctrl_c() -> anyhow::Result<()> {
    // epoll_wait returns EINTR after SIGSTOP/SIGCONT; the robot must carry on, not exit
    let mut swarm = TestSwarm::start("stopcont", "[swarm]\nduration = 0.0\n")?;
    let mut observer = swarm.observer()?;
    observer.wait_for_tick(50, Duration::from_secs(60))?;
    swarm.running().signal_robot(robot_id(1), Signal::SIGSTOP)?;
    std::thread::sleep(Duration::from_millis(200));
    swarm.running().signal_robot(robot_id(1), Signal::SIGCONT)?;
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        swarm.running().robot_exited(robot_id(1)).is_none(),
        "robot 1 exited after SIGCONT:
{}",
        swarm.log("robot-1")
    );
    drop(observer);
    let endings = swarm.finish(Duration::from_secs(2))?;
    assert!(
        endings.iter().all(|e| e.code == Some(0)),
        "{endings:?}\n{}",
        swarm.logs()
    );
    Ok(())
}

#[test]
fn robots_run_under_the_scheduling_policy_the_configuration_names() -> anyhow::Result<()> {
    use ipc_types::process::{SchedPolicy, sched_policy_of};
    for (scheduling, expected) in [
        ("batch", SchedPolicy::Batch),
        ("normal", SchedPolicy::Other),
    ] {
        let overlay = format!("[swarm]\nduration = 0.0\nscheduling = \"{scheduling}\"\n");
        let mut swarm = TestSwarm::start(&format!("sched-{scheduling}"), &overlay)?;
        let mut observer = swarm.observer()?;
        // ticking: every robot is past its start-up
        observer.wait_for_tick(20, Duration::from_secs(60))?;
        let policies: Vec<_> = (1..=3)
            .map(|r| {
                let pid = swarm
                    .running()
                    .robot_pid(robot_id(r))
                    .context("robot pid")?;
                Ok(sched_policy_of(pid)?)
            })
            .collect::<anyhow::Result<_>>()?;
        drop(observer);
        swarm.finish(Duration::from_secs(2))?;
        assert_eq!(policies, vec![expected; 3], "scheduling = {scheduling}");
    }
    Ok(())
}

#[test]
fn real_time_paces_ticks_to_the_wall_clock() -> anyhow::Result<()> {
    let mut swarm = TestSwarm::start("rt", "[swarm]\nduration = 2.0\nclock = \"realtime\"\n")?;
    swarm.wait_world(Duration::from_secs(60))?;
    let report = RunDir::at(swarm.dir())
        .read_world_report()
        .context("the world's report")?;
    let wall = report.wall_s;
    // a real-time world can run late on a loaded machine, never early
    assert!(wall >= 1.98, "2 simulated s took only {wall} wall s");
    let records = swarm.recording()?;
    let ticks = ticks(&records);
    assert_eq!(ticks.len(), 200);
    // robots answer in real time too: most ticks apply an actuation of every robot
    let answered = ticks.iter().filter(|t| t.actuations.len() == 3).count();
    assert!(
        answered > 150,
        "only {answered} of 200 ticks had every robot's answer"
    );
    // the world timed each tick from its first frame to its last answer, or counted it apart
    let timed = report.sense_to_act.context("sense to act timed")?;
    assert_eq!(
        timed.answered_ticks + timed.unanswered_ticks,
        200,
        "{timed:?}"
    );
    assert!(timed.answered_ticks > 150, "{timed:?}");
    assert!(0.0 < timed.p50_us && timed.p50_us <= timed.p99_us && timed.p99_us <= timed.max_us);
    // an answer after the tick was due came too late to count as that tick's
    assert!(timed.max_us < 10_000.0 * 1.05, "{timed:?}");
    swarm.finish(Duration::from_secs(2))?;
    Ok(())
}

#[test]
fn a_lockstep_world_without_robots_waits_and_still_ends_on_sigterm() -> anyhow::Result<()> {
    let mut swarm = TestSwarm::start("empty", "[swarm]\nduration = 0.0\n")?;
    let mut observer = swarm.observer()?;
    observer.wait_for_tick(100, Duration::from_secs(60))?;
    for id in 1..=3 {
        swarm.running().kill_robot(robot_id(id))?;
    }
    // once the world has seen them gone, its clock stands still
    std::thread::sleep(Duration::from_millis(300));
    let before = observer.wait_for_tick(0, Duration::from_secs(5))?.tick;
    std::thread::sleep(Duration::from_millis(500));
    let after = observer.wait_for_tick(0, Duration::from_secs(5))?.tick;
    assert_eq!(before, after, "a lockstep world with no robot ran on");
    drop(observer);
    let endings = swarm.finish(Duration::from_secs(5))?;
    let world = endings
        .iter()
        .find(|e| e.process == "world")
        .context("the world")?;
    assert_eq!(world.code, Some(0), "{endings:?}");
    assert!(world.took < Duration::from_secs(1), "{endings:?}");
    Ok(())
}
