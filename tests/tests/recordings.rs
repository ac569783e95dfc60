//! What a run leaves to look at afterwards: `run.mcap` read by a reader nobody here wrote, and
//! `swarm replay` finding lockstep, real-time and faulted runs identical, and a changed byte.

use std::path::{Path, PathBuf};
use std::process::Output;

use anyhow::Context;
use flight::{Call, read_flight, write_flight};
use ipc_types::messages::{SensorFrame, WireBytes};
use swarm_tests::{Scratch, program};

/// `swarm launch --quiet ARGS --out DIR/run`; the run directory.
fn launch(scratch: &Scratch, args: &[&str]) -> anyhow::Result<PathBuf> {
    let run = scratch.path().join("run");
    let out = program("swarm")?
        .arg("launch")
        .arg("--quiet")
        .args(args)
        .arg("--out")
        .arg(&run)
        .output()?;
    anyhow::ensure!(out.status.success(), "launch failed:\n{}", said(&out));
    Ok(run)
}

fn said(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// `swarm replay RUN ARGS`: its exit status and what it printed.
fn replay(run: &Path, args: &[&str]) -> anyhow::Result<(bool, String)> {
    let out = program("swarm")?
        .arg("replay")
        .arg(run)
        .args(args)
        .output()?;
    Ok((out.status.success(), said(&out)))
}

/// The Python with PyPI's `mcap` package: `MCAP_PYTHON`, as scripts/test.sh sets it up.
fn mcap_python() -> anyhow::Result<PathBuf> {
    let python = std::env::var_os("MCAP_PYTHON").map(PathBuf::from).context(
        "MCAP_PYTHON is not set: scripts/test.sh makes a virtual environment with PyPI's mcap \
         package and sets it (or: python3 -m venv target/py && target/py/bin/pip install mcap)",
    )?;
    anyhow::ensure!(
        python.exists(),
        "MCAP_PYTHON={} does not exist",
        python.display()
    );
    Ok(python)
}

#[test]
fn run_mcap_opens_in_pythons_mcap_package_with_every_channel_schema_and_count() -> anyhow::Result<()>
{
    let python = mcap_python()?;
    let scratch = Scratch::new("mcap")?;
    let run = launch(&scratch, &["--duration", "20", "--seed", "11"])?;
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/check_mcap.py");
    let out = std::process::Command::new(python)
        .arg(script)
        .arg(&run)
        .output()?;
    let text = said(&out);
    assert!(out.status.success(), "{text}");
    assert!(text.contains("0 mismatches"), "{text}");
    Ok(())
}

fn assert_identical(run: &Path, robots: usize) -> anyhow::Result<String> {
    let (ok, text) = replay(run, &[])?;
    assert!(ok, "{text}");
    assert!(text.contains("world: identical"), "{text}");
    let robots_identical = text.lines().filter(|l| l.contains(": identical, ")).count();
    assert!(
        robots_identical > robots,
        "each robot process and the world: {text}"
    );
    Ok(text)
}

#[test]
fn a_lockstep_run_replays_identically_and_one_changed_input_byte_is_found() -> anyhow::Result<()> {
    let scratch = Scratch::new("replay-lockstep")?;
    let run = launch(&scratch, &["--duration", "30", "--seed", "5"])?;
    assert_identical(&run, 3)?;
    // one byte of one sensor frame robot 2 took, its left eye's light, changed on disk
    let file = flight::run::flight_files(&run)?
        .into_iter()
        .find(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("robot-2-"))
        })
        .context("robot 2's flight record")?;
    let mut log = read_flight(&file)?;
    let input = log
        .entries
        .iter_mut()
        .filter_map(|e| match &mut e.call {
            Call::Frame(i) => Some(i),
            _ => None,
        })
        .nth(1000)
        .context("a 1001st frame")?;
    let mut frame = SensorFrame::from_wire_prefix(&input.bytes).context("a frame")?;
    let tick = frame.tick;
    let mut bits = frame.light_left.to_le_bytes();
    bits[7] ^= 0x01;
    frame.light_left = f64::from_le_bytes(bits);
    input.bytes = frame.as_wire_bytes().to_vec();
    std::fs::remove_file(&file)?;
    write_flight(&file, &log)?;
    let (ok, text) = replay(&run, &["--robot", "2"])?;
    assert!(!ok, "the changed byte went unnoticed: {text}");
    let line = text
        .lines()
        .find(|l| l.contains("DIFFERS"))
        .unwrap_or_default();
    assert!(line.contains(&format!("tick {tick})")), "{text}");
    assert!(
        line.contains("recorded") && line.contains("replayed"),
        "{text}"
    );
    // the world took the answers as they were, and still replays identically
    let (ok, text) = replay(&run, &["--world"])?;
    assert!(ok, "{text}");
    Ok(())
}

#[test]
fn a_real_time_run_replays_identically() -> anyhow::Result<()> {
    let scratch = Scratch::new("replay-realtime")?;
    let run = launch(&scratch, &["--realtime", "--duration", "4", "--seed", "3"])?;
    assert_identical(&run, 3)?;
    Ok(())
}

#[test]
fn a_faulted_run_with_respawns_replays_identically_incarnation_by_incarnation() -> anyhow::Result<()>
{
    let scratch = Scratch::new("replay-faulted")?;
    let plan = scratch.path().join("plan.txt");
    std::fs::write(&plan, "kill robot-3 at 1.5 s\nkill robot-1 at 3 s\n")?;
    let plan = plan.to_string_lossy().into_owned();
    let args = [
        "--realtime",
        "--respawn",
        "--duration",
        "6",
        "--faults",
        &plan,
    ];
    let run = launch(&scratch, &args)?;
    let text = assert_identical(&run, 5)?;
    assert!(text.contains("killed: recorded up to tick"), "{text}");
    assert_eq!(text.matches(", rejoined").count(), 2, "{text}");
    Ok(())
}
