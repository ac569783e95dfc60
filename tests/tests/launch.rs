//! `swarm launch` as a user runs it: its arguments checked before anything is made, a killed
//! launch that leaves nothing in the way of the next, a dead world named, and an exit code for
//! each way a run fails.

use std::io::Read as _;
use std::process::Stdio;
use std::time::{Duration, Instant};

use anyhow::Context;
use ipc_types::{Namespace, RemovedOnDrop};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use swarm_tests::{
    KilledOnDrop, Observer, Scratch, lock_holder, process_exists, program, unique_swarm_id,
};

/// `swarm launch` of a long run in the background, its output sent to `output()`.
fn background_launch(
    swarm: &str,
    out: &std::path::Path,
    output: fn() -> Stdio,
) -> anyhow::Result<KilledOnDrop> {
    let child = program("swarm")?
        .args([
            "launch",
            "--quiet",
            "--duration",
            "600",
            "--swarm",
            swarm,
            "--out",
        ])
        .arg(out)
        .stdout(output())
        .stderr(output())
        .spawn()?;
    Ok(KilledOnDrop(child))
}

/// Waits until the swarm's world has run `ticks` ticks; returns the world's pid.
fn running_world(ns: &Namespace, ticks: u64) -> anyhow::Result<u32> {
    let end = Instant::now() + Duration::from_secs(60);
    while Instant::now() < end {
        if let Some(pid) = lock_holder(ns, "world")
            && let Ok(mut observer) = Observer::attach(ns, 3)
            && observer
                .wait_for_tick(ticks, Duration::from_secs(30))
                .is_ok()
        {
            return Ok(pid);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    anyhow::bail!("the world of swarm {} did not run", ns.id())
}

fn gone_within(pid: u32, timeout: Duration) -> bool {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if !process_exists(pid) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

#[test]
fn a_killed_launcher_leaves_nothing_in_the_way_of_the_next_launch_of_its_swarm()
-> anyhow::Result<()> {
    let scratch = Scratch::new("killed-launcher")?;
    let swarm = unique_swarm_id("klnch");
    let ns = RemovedOnDrop(Namespace::new(&swarm)?);
    let mut launcher = background_launch(&swarm, &scratch.path().join("first"), Stdio::null)?;
    let world = running_world(&ns.0, 50)?;
    launcher.0.kill()?;
    launcher.0.wait()?;
    assert!(
        gone_within(world, Duration::from_secs(10)),
        "the world outlived its launcher"
    );
    assert!(
        !ns.0.files().is_empty(),
        "the killed launch left nothing: nothing to show"
    );
    let out = program("swarm")?
        .args([
            "launch",
            "--quiet",
            "--duration",
            "2",
            "--swarm",
            &swarm,
            "--out",
        ])
        .arg(scratch.path().join("second"))
        .output()?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("an earlier, killed launch of swarm"),
        "{stdout}"
    );
    assert!(ns.0.files().is_empty(), "{:?}", ns.0.files());
    Ok(())
}

#[test]
fn a_dead_world_is_named_the_summary_written_and_the_launch_fails_with_its_code()
-> anyhow::Result<()> {
    let scratch = Scratch::new("dead-world")?;
    let swarm = unique_swarm_id("dworld");
    let ns = RemovedOnDrop(Namespace::new(&swarm)?);
    let run = scratch.path().join("run");
    let mut launcher = background_launch(&swarm, &run, Stdio::piped)?;
    let world = running_world(&ns.0, 100)?;
    kill(Pid::from_raw(world as i32), Signal::SIGKILL)?;
    let end = Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(status) = launcher.0.try_wait()? {
            break status;
        }
        anyhow::ensure!(
            Instant::now() < end,
            "the launch did not end after its world died"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut stdout = String::new();
    launcher
        .0
        .stdout
        .take()
        .context("its output")?
        .read_to_string(&mut stdout)?;
    assert_eq!(status.code(), Some(3), "{stdout}");
    assert!(
        stdout.contains("the world process died (signal 9) at tick"),
        "{stdout}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json"))?)?;
    assert_eq!(summary["end"], "world_died", "{summary}");
    // the recording holds every tick up to the last block the world wrote before it died
    let recorded = summary["ticks"].as_u64().context("ticks")?;
    assert!(
        recorded + world_engine::recording::FLUSH_EVERY_RECORDS as u64 >= 100,
        "{summary}"
    );
    assert!(
        summary["recording_damage"].is_null() || recorded > 0,
        "{summary}"
    );
    assert!(ns.0.files().is_empty(), "{:?}", ns.0.files());
    Ok(())
}

#[test]
fn a_robot_the_supervisor_gives_up_on_ends_the_launch_with_its_code() -> anyhow::Result<()> {
    let scratch = Scratch::new("gave-up")?;
    let plan = scratch.path().join("plan.txt");
    std::fs::write(
        &plan,
        "kill robot-2 at 0.5 s\nkill robot-2 at 0.8 s\nkill robot-2 at 1.1 s\nkill robot-2 at 1.5 s\n",
    )?;
    let out = program("swarm")?
        .args([
            "launch",
            "--quiet",
            "--realtime",
            "--respawn",
            "--duration",
            "3",
            "--faults",
        ])
        .arg(&plan)
        .arg("--out")
        .arg(scratch.path().join("run"))
        .output()?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(4),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("the supervisor gave up on robot-2"),
        "{stdout}"
    );
    Ok(())
}

#[test]
fn a_swarm_id_that_could_leave_runs_is_refused_before_anything_is_made() -> anyhow::Result<()> {
    let scratch = Scratch::new("bad-id")?;
    for bad in ["../../escape", "a/b"] {
        let out = program("swarm")?
            .current_dir(scratch.path())
            .args(["launch", "--quiet", "--duration", "1", "--swarm", bad])
            .output()?;
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{bad} was taken");
        assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
        assert!(stderr.contains("swarm id"), "{stderr}");
        let made: Vec<_> = std::fs::read_dir(scratch.path())?
            .flatten()
            .map(|e| e.path())
            .collect();
        assert!(made.is_empty(), "{bad}: made {made:?}");
    }
    Ok(())
}

#[test]
fn a_run_directory_holds_the_config_that_lets_iceoryx2s_own_tools_look_in() -> anyhow::Result<()> {
    use iceoryx2::node::NodeView;
    use iceoryx2::prelude::*;
    let scratch = Scratch::new("iox2-config")?;
    let swarm = unique_swarm_id("ic");
    let out = scratch.path().join("run");
    let mut launch = KilledOnDrop(
        program("swarm")?
            .args(["launch", "--duration", "600", "--swarm", &swarm, "--out"])
            .arg(&out)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()?,
    );
    let ns = Namespace::new(&swarm)?;
    let _files = RemovedOnDrop(ns.clone());
    running_world(&ns, 5)?;
    // read as a tool nobody here wrote reads it: the file alone, through iceoryx2's own loader
    let path = out.join("config/iceoryx2.toml");
    let file =
        FilePath::new(path.to_string_lossy().as_bytes()).map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let config =
        iceoryx2::config::Config::from_file(&file).map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let mut names = Vec::new();
    Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Alive(v) = state
            && let Some(d) = v.details()
        {
            names.push(d.name().to_string());
        }
        CallbackProgression::Continue
    })
    .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    assert!(
        names.iter().any(|n| n == "world"),
        "nodes seen through the file: {names:?}"
    );
    let _ = launch.0.kill();
    let _ = launch.0.wait();
    let mut said = String::new();
    if let Some(mut stdout) = launch.0.stdout.take() {
        stdout.read_to_string(&mut said)?;
    }
    assert!(
        said.contains(&format!("swarm {swarm}")) && said.contains("iox2 service list"),
        "the launch said: {said}"
    );
    Ok(())
}

#[test]
fn a_swarm_of_more_than_sixty_four_robots_decides_every_round_and_ends_of_itself()
-> anyhow::Result<()> {
    // ids past 64 are where a set of robots takes a second word, in every process
    const ROBOTS: usize = 72;
    let scratch = Scratch::new("large-swarm")?;
    let swarm = unique_swarm_id("ls");
    let out = scratch.path().join("run");
    let ns = Namespace::new(&swarm)?;
    let _files = RemovedOnDrop(ns.clone());
    let run = program("swarm")?
        .args(["launch", "--quiet", "--no-flight-record", "--duration", "1"])
        .args(["--robots", &ROBOTS.to_string(), "--swarm", &swarm, "--out"])
        .arg(&out)
        .output()?;
    let said = String::from_utf8_lossy(&run.stdout);
    assert_eq!(run.status.code(), Some(0), "{said}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    let rounds = &summary["rounds"];
    assert_eq!(rounds["complete"].as_u64(), Some(20), "{rounds}");
    assert_eq!(rounds["incomplete"].as_u64(), Some(0), "{rounds}");
    let robots = summary["per_robot"].as_array().context("per_robot")?;
    assert_eq!(robots.len(), ROBOTS);
    for r in robots {
        assert_eq!(
            r["ticks"].as_u64(),
            Some(100),
            "took part in every tick: {r}"
        );
    }
    let processes = summary["processes"].as_array().context("processes")?;
    assert_eq!(processes.len(), ROBOTS + 1);
    for p in processes {
        assert_eq!(p["exit_code"].as_i64(), Some(0), "{p}");
        assert_eq!(p["forced"].as_bool(), Some(false), "ended of itself: {p}");
    }
    Ok(())
}
