//! `swarm echo` and `swarm hz` attached to a running swarm, with a stranger publishing on it.

use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;
use ipc_types::messages::{Heartbeat, PROTOCOL_VERSION, Status};
use swarm_tests::{KilledOnDrop, TestSwarm, program};

/// `swarm VERB ARGS --swarm ID`, its stdout piped.
fn tool(verb: &str, args: &[&str], swarm: &str) -> anyhow::Result<KilledOnDrop> {
    let child: Child = program("swarm")?
        .arg(verb)
        .args(args)
        .args(["--swarm", swarm])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()?;
    Ok(KilledOnDrop(child))
}

/// Waits for `tool` to end by itself within `timeout`; what it printed.
fn output_of(mut tool: KilledOnDrop, timeout: Duration) -> anyhow::Result<String> {
    let end = Instant::now() + timeout;
    while tool.0.try_wait()?.is_none() {
        anyhow::ensure!(Instant::now() < end, "it did not end within {timeout:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut text = String::new();
    if let Some(mut out) = tool.0.stdout.take() {
        std::io::Read::read_to_string(&mut out, &mut text)?;
    }
    Ok(text)
}

#[test]
fn echo_prints_a_services_samples_as_json_with_who_sent_each_and_hz_its_rate() -> anyhow::Result<()>
{
    let mut swarm = TestSwarm::start("echo", "[swarm]\nclock = \"realtime\"\nduration = 60.0\n")?;
    let id = swarm.namespace().id().to_string();
    let mut observer = swarm.observer()?;
    observer.wait_for_tick(20, Duration::from_secs(60))?;
    let echo = tool("echo", &["group/heartbeat", "--count", "40"], &id)?;
    let hz = tool("hz", &["world/sensors/1", "--duration", "2.5"], &id)?;
    // a stranger's heartbeat in robot 2's name, among the real ones
    std::thread::sleep(Duration::from_millis(300));
    observer.send_heartbeat(Heartbeat {
        protocol: PROTOCOL_VERSION,
        robot_id: 2,
        status: Status::Member as u8,
        seq: 424_242,
        ..Heartbeat::default()
    })?;
    let echoed = output_of(echo, Duration::from_secs(30))?;
    let lines: Vec<serde_json::Value> = echoed
        .lines()
        .map(serde_json::from_str)
        .collect::<Result<_, _>>()
        .with_context(|| format!("not JSON lines:\n{echoed}"))?;
    assert_eq!(lines.len(), 40, "{echoed}");
    assert!(lines.iter().all(|l| l["service"] == "group/heartbeat"));
    let real = lines
        .iter()
        .filter(|l| l["from"] == format!("robot-{}", l["message"]["robot_id"]))
        .count();
    assert!(real >= 30, "heartbeats from their robots: {echoed}");
    let forged: Vec<_> = lines
        .iter()
        .filter(|l| l["message"]["seq"] == 424_242)
        .collect();
    assert_eq!(forged.len(), 1, "{echoed}");
    assert_eq!(
        forged[0]["from"],
        "a process that holds no identity of the swarm"
    );
    let rates = output_of(hz, Duration::from_secs(30))?;
    let first = rates.lines().next().context("a line of hz")?;
    assert!(first.starts_with("world/sensors/1: "), "{rates}");
    let hz: f64 = first["world/sensors/1: ".len()..]
        .split(' ')
        .next()
        .and_then(|n| n.parse().ok())
        .context("a rate")?;
    // the world's control rate is 100 Hz in real time; a loaded machine may lag a little
    assert!((60.0..=110.0).contains(&hz), "{rates}");
    drop(observer);
    swarm.finish(Duration::from_secs(5))?;
    Ok(())
}

#[test]
fn a_service_that_is_not_one_is_refused_with_the_ones_there_are() -> anyhow::Result<()> {
    let out = program("swarm")?
        .args([
            "echo",
            "group/relay/7",
            "--swarm",
            "nosuchswarm",
            "--robots",
            "3",
        ])
        .output()?;
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("is not a service of a swarm of 3 robots"),
        "{err}"
    );
    assert!(err.contains("group/relay/3"), "{err}");
    Ok(())
}

/// A tmux server of the test's own (`tmux -L NAME`), killed with everything in it on drop.
struct Tmux(String);

impl Tmux {
    fn run(&self, args: &[&str]) -> anyhow::Result<String> {
        let out = std::process::Command::new("tmux")
            .arg("-L")
            .arg(&self.0)
            .args(args)
            .output()
            .context("tmux (the terminal swarm top is tested in) must be installed")?;
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    }

    fn screen(&self) -> anyhow::Result<String> {
        self.run(&["capture-pane", "-p", "-t", "top"])
    }

    /// Waits until the screen shows every one of `texts`; the screen.
    fn until_shown(&self, texts: &[&str], timeout: Duration) -> anyhow::Result<String> {
        let end = Instant::now() + timeout;
        loop {
            let screen = self.screen()?;
            if texts.iter().all(|t| screen.contains(t)) {
                return Ok(screen);
            }
            anyhow::ensure!(Instant::now() < end, "never showed {texts:?}:\n{screen}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = self.run(&["kill-server"]);
    }
}

#[test]
fn swarm_top_shows_a_running_swarm_and_the_roster_change_of_a_fault() -> anyhow::Result<()> {
    let scratch = swarm_tests::Scratch::new("top")?;
    let plan = scratch.path().join("plan.txt");
    std::fs::write(&plan, "kill robot-2 at 4 s\n")?;
    let swarm = swarm_tests::unique_swarm_id("top");
    let _launch = KilledOnDrop(
        program("swarm")?
            .args([
                "launch",
                "--quiet",
                "--realtime",
                "--respawn",
                "--duration",
                "20",
            ])
            .arg("--faults")
            .arg(&plan)
            .args(["--swarm", &swarm, "--out"])
            .arg(scratch.path().join("run"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()?,
    );
    let ns = ipc_types::Namespace::new(&swarm)?;
    let _files = ipc_types::RemovedOnDrop(ns.clone());
    let end = Instant::now() + Duration::from_secs(30);
    while ns.holder_alive(ipc_types::WORLD_PROCESS).is_none() {
        anyhow::ensure!(Instant::now() < end, "the swarm did not start");
        std::thread::sleep(Duration::from_millis(50));
    }
    let top_cmd = format!(
        "{} top --swarm {swarm}",
        swarm_tests::bin_dir()?.join("swarm").display()
    );
    let tmux = Tmux(format!("cirba-{swarm}"));
    tmux.run(&[
        "new-session",
        "-d",
        "-s",
        "top",
        "-x",
        "160",
        "-y",
        "50",
        &top_cmd,
    ])?;
    let first = tmux.until_shown(
        &["robot-1", "robot-2", "robot-3", "pivot"],
        Duration::from_secs(30),
    )?;
    assert!(
        first.contains("epoch 1: robot-3 leads [1 2 3]") || first.contains("leads"),
        "{first}"
    );
    // the kill at 4 s: robot 2 leaves the roster, is restarted, and comes back
    let after = tmux.until_shown(
        &["leads [1 3]", "robot-2 restarted", "leads [1 2 3]"],
        Duration::from_secs(40),
    )?;
    assert!(after.contains("fault: kill robot-2"), "{after}");
    tmux.run(&["send-keys", "-t", "top", "s"])?;
    tmux.until_shown(&["sorted by light"], Duration::from_secs(10))?;
    tmux.run(&["send-keys", "-t", "top", "p"])?;
    tmux.until_shown(&["(paused)"], Duration::from_secs(10))?;
    tmux.run(&["send-keys", "-t", "top", "q"])?;
    let end = Instant::now() + Duration::from_secs(10);
    while tmux.run(&["list-sessions"])?.contains("top:") {
        anyhow::ensure!(Instant::now() < end, "swarm top did not end on q");
        std::thread::sleep(Duration::from_millis(100));
    }
    let nodes = ns.nodes()?;
    assert!(
        nodes.iter().all(|n| n.name.as_deref() != Some("top")),
        "swarm top left its node behind: {nodes:?}"
    );
    Ok(())
}
