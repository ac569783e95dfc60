//! The latency profiler against real processes: its numbers must be real.

use std::collections::BTreeMap;
use supervisor::run_dir::RunDir;

use anyhow::Context;
use swarm_tests::{Scratch, program};

#[test]
fn the_profilers_rounds_are_as_many_as_asked_and_their_legs_add_up() -> anyhow::Result<()> {
    let dir = Scratch::new("profile")?;
    let out = dir.path().join("profile");
    // a budget no round can meet: the profile must still be written, then fail
    let run = program("swarm")?
        .args([
            "profile-latency",
            "--robots",
            "3",
            "--rounds",
            "300",
            "--rate",
            "200",
        ])
        .args(["--budget", "p99=1ns", "--out"])
        .arg(&out)
        .arg("--trace")
        .arg(out.join("trace.json"))
        .output()?;
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "the budget was exceeded: {stdout}");
    assert!(stderr.contains("budget exceeded"), "{stderr}");
    for system in [
        "swarm",
        "iceoryx2 ",
        "iceoryx2-futex",
        "uds",
        "iceoryx2+world",
    ] {
        assert!(
            stdout
                .lines()
                .any(|l| l.starts_with(system) && l.contains("end to end")),
            "{stdout}"
        );
    }

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("latency.json"))?)?;
    let systems = report["systems"].as_array().context("systems")?;
    assert_eq!(systems.len(), 5);
    for s in systems {
        assert_eq!(s["rounds"], 300, "{}", s["system"]);
        let legs: Vec<&str> = s["legs"]
            .as_array()
            .context("legs")?
            .iter()
            .filter_map(|l| l[0].as_str())
            .collect();
        assert_eq!(legs, ["hop 1", "hop 2", "broadcast"]);
    }

    // every round: its legs, in order, add up to its end to end to the nanosecond
    let csv = std::fs::read_to_string(out.join("latency.csv"))?;
    let mut rounds: BTreeMap<(String, u64), Vec<(String, u64)>> = BTreeMap::new();
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let [system, round, leg, ns] = f.as_slice() else {
            anyhow::bail!("bad line {line}");
        };
        rounds
            .entry((system.to_string(), round.parse()?))
            .or_default()
            .push((leg.to_string(), ns.parse()?));
    }
    assert_eq!(rounds.len(), 1500, "300 rounds of each of the five");
    for ((system, round), legs) in &rounds {
        let names: Vec<&str> = legs.iter().map(|(l, _)| l.as_str()).collect();
        assert_eq!(
            names,
            ["hop 1", "hop 2", "broadcast", "end to end"],
            "{system} {round}"
        );
        let sum: u64 = legs[..3].iter().map(|(_, ns)| ns).sum();
        assert_eq!(sum, legs[3].1, "{system} round {round}");
        assert!(legs[3].1 > 0, "{system} round {round} took no time");
    }
    assert!(out.join("latency.png").exists());

    // rounds never decided are gaps among the measured round numbers, and are told
    let gaps = &report["swarm_round_gaps"];
    let missing = gaps["missing"].as_u64().context("missing")?;
    let decided = gaps["decided"].as_u64().context("decided")?;
    assert!(decided >= 300, "{decided} decided, 300 measured");
    let swarm: Vec<u64> = rounds
        .keys()
        .filter(|(system, _)| system == "swarm")
        .map(|(_, round)| *round)
        .collect();
    let span = swarm.last().context("swarm rounds")? - swarm.first().context("swarm rounds")? + 1;
    assert!(
        missing <= span - 300,
        "{missing} missing in a span of {span}"
    );
    assert!(
        stdout.contains(&format!(
            "never decided between the measured ones: {missing} of {}",
            decided + missing
        )),
        "{stdout}"
    );
    // and so is the host's steal time over them, where the kernel counts it
    if let Some(steal) = report["host_steal"].as_object() {
        let near = steal["missing_near_steal"].as_u64().context("near steal")?;
        let stolen = steal["stolen_ms"].as_f64().context("stolen")?;
        assert!(near <= missing, "{near} of {missing} undecided rounds");
        assert!(stolen >= 0.0, "{stolen} ms stolen");
        assert!(
            stdout.contains(&format!(
                "{near} of the {missing} undecided rounds were due within"
            )),
            "{stdout}"
        );
    }

    // the world's late ticks come from its own report, written as it ended
    let late = report["world_late_ticks"]
        .as_u64()
        .context("the world's late ticks")?;
    let world = RunDir::at(out.join("swarm"))
        .read_world_report()
        .context("the world's report")?;
    assert_eq!(world.late_ticks, late);
    let ticks = world.ticks;
    assert!(late <= ticks, "{late} late of {ticks} ticks");
    assert!(
        stdout.contains(&format!("the world started {late} of its ticks")),
        "{stdout}"
    );

    // sense to act: the swarm's from its world's report, its floor's from the floor's world,
    // which sent a frame for every tick (200 of warm-up and 300 measured)
    let rows = report["sense_to_act"].as_array().context("sense_to_act")?;
    let row = |system: &str| rows.iter().find(|r| r["system"] == system).cloned();
    let swarm_row = row("swarm").context("the swarm's sense to act")?;
    let sense = world.sense_to_act.context("the world's sense to act")?;
    assert_eq!(swarm_row["p50_us"].as_f64(), Some(sense.p50_us));
    assert_eq!(
        swarm_row["answered_ticks"].as_u64(),
        Some(sense.answered_ticks)
    );
    let floor = row("iceoryx2+world").context("the floor's sense to act")?;
    let answered = floor["answered_ticks"].as_u64().context("answered")?;
    let unanswered = floor["unanswered_ticks"].as_u64().context("unanswered")?;
    assert_eq!(answered + unanswered, 500, "{floor}");
    assert!(answered >= 400, "{floor}");
    for r in [&swarm_row, &floor] {
        let (p50, p99, max) = (
            r["p50_us"].as_f64().context("p50")?,
            r["p99_us"].as_f64().context("p99")?,
            r["max_us"].as_f64().context("max")?,
        );
        assert!(0.0 < p50 && p50 <= p99 && p99 <= max, "{r}");
    }
    let relay_bytes = size_of::<ipc_types::messages::RelayFrame>();
    let floor_world = out.join(format!("floor-iceoryx2+world-{relay_bytes}/world.csv"));
    let floor_world = std::fs::read_to_string(floor_world).context("the floor's world.csv")?;
    let ticks: Vec<Vec<u64>> = floor_world
        .lines()
        .skip(1)
        .map(|l| l.split(',').filter_map(|v| v.parse().ok()).collect())
        .collect();
    assert_eq!(ticks.len(), 500);
    assert!(
        ticks.iter().all(|t| t.len() == 4 && t[3] <= 3),
        "{floor_world}"
    );
    let ratio = report["sense_over_floor"][0].as_f64().context("ratio")?;
    assert!(
        stdout.contains(&format!(
            "swarm / iceoryx2+world floor, sense to act: {ratio:.2}× at p50"
        )),
        "{stdout}"
    );

    // the trace: a track per robot, spans that never run backwards
    let trace: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("trace.json"))?)?;
    let spans: Vec<&serde_json::Value> = trace["traceEvents"]
        .as_array()
        .context("events")?
        .iter()
        .filter(|e| e["ph"] == "X")
        .collect();
    for robot in 1..=3 {
        assert!(
            spans.iter().any(|e| e["tid"] == robot),
            "no span of robot-{robot}"
        );
    }
    assert!(
        spans
            .iter()
            .all(|e| e["dur"].as_f64().is_some_and(|d| d >= 0.0))
    );
    assert!(
        spans
            .iter()
            .any(|e| e["name"] == "folding, group gains, broadcasting")
    );
    Ok(())
}
