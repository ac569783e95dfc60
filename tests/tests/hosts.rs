//! A swarm across hosts: network namespaces with addresses of their own, joined by a veth
//! pair, each host with its own shared memory, supervisor and gateway (as root).

use std::time::{Duration, Instant};

use anyhow::Context as _;

use swarm_tests::hosts::HostSwarm;
use swarm_tests::{Observer, TestSwarm, robot_id};
use world_engine::recording::{Record, read_recording};

/// Lockstep, patient enough that a hop between hosts never misses an answer.
const LOCKSTEP: &str = "[swarm]\nduration = 10.0\nanswer_deadline_ms = 20000\nseed = 5\n";

/// Where two recordings part: the first record that differs, in both (compared as printed,
/// so that even the sign of a zero counts, as it does in the file's bytes).
fn first_difference(a: &[Record], b: &[Record]) -> Option<String> {
    let i = a
        .iter()
        .zip(b)
        .position(|(x, y)| format!("{x:?}") != format!("{y:?}"))?;
    let (x, y) = (format!("{:?}", a[i]), format!("{:?}", b[i]));
    let at = x
        .bytes()
        .zip(y.bytes())
        .position(|(p, q)| p != q)
        .unwrap_or(0);
    let from = x[..at]
        .rfind("Record {")
        .unwrap_or(0)
        .max(at.saturating_sub(160));
    let window = |t: &str| {
        t.get(from..(at + 60).min(t.len()))
            .unwrap_or_default()
            .to_string()
    };
    Some(format!(
        "record {i}:\n  one host: …{}\n  two:      …{}",
        window(&x),
        window(&y)
    ))
}

/// Runs the lockstep swarm on one host, then over hosts with `robots_on` (host `a` with the
/// world first), and checks that both recordings are the same, record by record and byte for
/// byte.
fn records_as_one_host(tag: &str, robots_on: &[Vec<u16>]) -> anyhow::Result<()> {
    let mut one = TestSwarm::start(&format!("one{tag}"), LOCKSTEP)?;
    one.wait_world(Duration::from_secs(120))?;
    let (alone, alone_bytes) = (one.recording()?, one.recording_bytes()?);
    one.finish(Duration::from_secs(2))?;

    let mut over = HostSwarm::start_over(tag, LOCKSTEP, robots_on)?;
    let ended = over.host(0).wait_world(Duration::from_secs(120));
    let logs = over.logs();
    assert!(
        ended.is_some_and(|s| s.success()),
        "the world on host a did not end well: {ended:?}\n{logs}"
    );
    let across = read_recording(&over.recording())?;
    if let Some(at) = first_difference(&alone, &across) {
        panic!("robots on {robots_on:?}: the recordings part at {at}\n{logs}");
    }
    assert_eq!(alone.len(), across.len());
    assert_eq!(
        std::fs::read(over.recording())?,
        alone_bytes,
        "byte for byte"
    );
    Ok(())
}

#[test]
fn a_lockstep_swarm_over_two_hosts_records_what_it_records_on_one() -> anyhow::Result<()> {
    records_as_one_host("two", &[vec![1, 2], vec![3]])
}

#[test]
fn a_lockstep_swarm_over_three_hosts_records_what_it_records_on_one() -> anyhow::Result<()> {
    // a robot on each host: every hop of the relay crosses between hosts
    records_as_one_host("three", &[vec![1], vec![2], vec![3]])
}

/// Real time, until stopped: faults land in wall time. At 20 Hz a round has the time for its
/// hops between hosts in these debug builds (the latency is the profile's to measure).
const REALTIME: &str = "[swarm]\nclock = \"realtime\"\nduration = 0.0\ncontrol_hz = 20.0\n";

// The fault tests bound each step generously (a loaded machine is slow, not wrong) and print
// how long it took; the figures of a quiet machine are in docs/PERFORMANCE.md.

/// Waits up to `timeout` for a decision broadcast, as host `a` sees it, over every robot of
/// `roster` (ascending) and no other; how long it took.
fn until_roster(
    observer: &mut Observer,
    roster: &[u16],
    timeout: Duration,
) -> anyhow::Result<Duration> {
    let start = Instant::now();
    let mut last = None;
    while start.elapsed() < timeout {
        let seen = observer.broadcasts();
        if seen.iter().any(|b| swarm_tests::decides_over(b, roster)) {
            return Ok(start.elapsed());
        }
        last = seen.last().copied().or(last);
        std::thread::sleep(Duration::from_millis(2));
    }
    let last = last.map(|b| {
        format!(
            "kind {} epoch {:#x} round {} count {} roster {:?}",
            b.kind,
            b.epoch,
            b.round,
            b.count,
            b.roster_in_use()
        )
    });
    anyhow::bail!("no round over {roster:?} within {timeout:?}; the last broadcast: {last:?}")
}

/// Runs a swarm over two hosts (robots 1 and 2 on host a, 3 on host b) until every robot
/// decides, does `fault`, waits for the rest to decide without robot 3, does `heal`, and waits
/// for all three again; how long the two waits took.
fn fault_and_heal(
    tag: &str,
    fault: impl FnOnce(&mut HostSwarm) -> anyhow::Result<()>,
    heal: impl FnOnce(&mut HostSwarm) -> anyhow::Result<()>,
) -> anyhow::Result<(Duration, Duration)> {
    let mut two = HostSwarm::start(tag, REALTIME, &[1, 2])?;
    let robots = two.config().swarm.robots;
    let mut observer = Observer::attach(two.host(0).namespace(), robots)?;
    let run = || -> anyhow::Result<(Duration, Duration)> {
        until_roster(&mut observer, &[1, 2, 3], Duration::from_secs(30))?;
        fault(&mut two)?;
        let without = until_roster(&mut observer, &[1, 2], Duration::from_secs(10))?;
        heal(&mut two)?;
        let again = until_roster(&mut observer, &[1, 2, 3], Duration::from_secs(20))?;
        Ok((without, again))
    };
    let outcome = run();
    let logs = two.logs();
    outcome.map_err(|e| anyhow::anyhow!("{e:#}\n{logs}"))
}

#[test]
fn a_robot_killed_on_another_host_is_found_and_taken_back_when_restarted() -> anyhow::Result<()> {
    let (found, back) = fault_and_heal(
        "kill",
        |two| Ok(two.host(1).kill_robot(robot_id(3)).map(|_| ())?),
        |two| Ok(two.host(1).start_robot(robot_id(3))?),
    )?;
    eprintln!("robot 3 killed on host b: found in {found:?}, back {back:?} after its restart");
    Ok(())
}

#[test]
fn a_cut_off_host_is_left_behind_and_joins_again_when_the_link_heals() -> anyhow::Result<()> {
    let (left, joined) = fault_and_heal(
        "cut",
        |two| two.net().set_link(1, false),
        |two| {
            std::thread::sleep(Duration::from_secs(2));
            two.net().set_link(1, true)
        },
    )?;
    eprintln!("host b cut off: the rest went on in {left:?}, one swarm {joined:?} after the heal");
    Ok(())
}

#[test]
fn a_host_cut_by_swarm_inject_is_left_behind_and_joins_again() -> anyhow::Result<()> {
    let plan = swarm_tests::Scratch::new("inject-cut")?;
    let plan_file = plan.path().join("plan.txt");
    std::fs::write(&plan_file, "cut host-b at 0 s for 2 s\n")?;
    let injector = std::cell::RefCell::new(None);
    let (left, joined) = fault_and_heal(
        "icut",
        |two| {
            let child = swarm_tests::program("swarm")?
                .args(["inject", "--swarm", two.swarm(), "--plan"])
                .arg(&plan_file)
                .arg("--hosts")
                .arg(two.layout_file())
                .args(["--host", "b", "--netns", two.net().netns(1)])
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()?;
            *injector.borrow_mut() = Some(swarm_tests::KilledOnDrop(child));
            Ok(())
        },
        |_| {
            // the injector heals the link itself and ends once the plan is done
            let mut child = injector.borrow_mut().take().context("the injector")?;
            let status = child.0.wait()?;
            let said = output_of(&mut child);
            anyhow::ensure!(status.success(), "swarm inject: {status:?}\n{said}");
            anyhow::ensure!(
                said.contains("fault: cut host b") && said.contains("fault: heal host b"),
                "swarm inject said: {said}"
            );
            Ok(())
        },
    )?;
    eprintln!(
        "host b cut by swarm inject: the rest went on in {left:?}, one swarm {joined:?} after the heal"
    );
    Ok(())
}

/// What an ended child printed, on stdout then stderr.
fn output_of(child: &mut swarm_tests::KilledOnDrop) -> String {
    use std::io::Read as _;
    let mut text = String::new();
    if let Some(mut out) = child.0.stdout.take() {
        let _ = out.read_to_string(&mut text);
    }
    if let Some(mut err) = child.0.stderr.take() {
        let _ = err.read_to_string(&mut text);
    }
    text
}

/// `swarm launch` of host `host` (in network namespace `netns`) of the swarm `swarm` laid out
/// in `layout`, with `extra` arguments, its run directory `out`.
fn launch_host(
    (swarm, layout, out): (&str, &std::path::Path, &std::path::Path),
    host: &str,
    netns: &str,
    extra: &[&str],
) -> anyhow::Result<swarm_tests::KilledOnDrop> {
    let child = swarm_tests::program("swarm")?
        .args(["launch", "--quiet", "--swarm", swarm])
        .args(extra)
        .arg("--hosts")
        .arg(layout)
        .args(["--host", host, "--netns", netns])
        .arg("--out")
        .arg(out.join(host))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()?;
    Ok(swarm_tests::KilledOnDrop(child))
}

/// Waits up to two minutes for both launches to end, and checks that both ended well; what
/// each printed.
fn both_end_well(
    a: &mut swarm_tests::KilledOnDrop,
    b: &mut swarm_tests::KilledOnDrop,
) -> anyhow::Result<(String, String)> {
    let end = Instant::now() + Duration::from_secs(120);
    let (mut ended_a, mut ended_b) = (None, None);
    while Instant::now() < end && (ended_a.is_none() || ended_b.is_none()) {
        ended_a = ended_a.or(a.0.try_wait()?);
        ended_b = ended_b.or(b.0.try_wait()?);
        std::thread::sleep(Duration::from_millis(50));
    }
    let (out_a, out_b) = (output_of(a), output_of(b));
    assert!(
        ended_a.is_some_and(|s| s.success()) && ended_b.is_some_and(|s| s.success()),
        "host a: {ended_a:?}\n{out_a}\nhost b: {ended_b:?}\n{out_b}"
    );
    Ok((out_a, out_b))
}

fn summary_of(dir: &std::path::Path) -> anyhow::Result<serde_json::Value> {
    Ok(serde_json::from_str(&std::fs::read_to_string(
        dir.join("summary.json"),
    )?)?)
}

#[test]
fn a_launch_on_each_host_runs_one_swarm_and_the_world_host_reports_it() -> anyhow::Result<()> {
    let net = swarm_tests::hosts::Hosts::new(2)?;
    let dir = swarm_tests::Scratch::new("launch-hosts")?;
    let layout = dir.path().join("hosts.toml");
    std::fs::write(&layout, net.layout(&[vec![1], vec![2, 3]]))?;
    let swarm = swarm_tests::unique_swarm_id("lh");
    let run = (swarm.as_str(), layout.as_path(), dir.path());
    let five = ["--duration", "5"];
    // without the swarm's credentials a host starts nothing, and says how to make them
    let mut refused = launch_host(run, "a", net.netns(0), &five)?;
    let status = refused.0.wait()?;
    let said = output_of(&mut refused);
    assert!(
        !status.success()
            && said.contains("hosts.credentials/ca.pem")
            && said.contains("swarm credentials"),
        "{status:?}: {said}"
    );
    let made = swarm_tests::program("swarm")?
        .args(["credentials", "--hosts"])
        .arg(&layout)
        .output()?;
    assert!(made.status.success(), "{made:?}");
    let mut a = launch_host(run, "a", net.netns(0), &five)?;
    let mut b = launch_host(run, "b", net.netns(1), &five)?;
    let (out_a, _) = both_end_well(&mut a, &mut b)?;
    let summary = summary_of(&dir.path().join("a"))?;
    let complete = summary["rounds"]["complete"].as_u64().unwrap_or(0);
    let robots = summary["per_robot"].as_array().map_or(0, Vec::len);
    assert!(
        complete > 0 && robots == 3,
        "host a's summary: {summary}\n{out_a}"
    );
    assert!(
        dir.path().join("a/recording.bin").is_file()
            && !dir.path().join("b/recording.bin").exists(),
        "the world records on its host only"
    );
    Ok(())
}

#[test]
fn the_same_fault_plan_on_every_host_cuts_a_host_off_and_heals_it() -> anyhow::Result<()> {
    let net = swarm_tests::hosts::Hosts::new(2)?;
    let dir = swarm_tests::Scratch::new("cut-plan")?;
    let layout = dir.path().join("hosts.toml");
    std::fs::write(&layout, net.layout(&[vec![1, 2], vec![3]]))?;
    let plan = dir.path().join("plan.txt");
    std::fs::write(&plan, "cut host-b at 2 s for 2 s\nkill robot-3 at 6 s\n")?;
    let made = swarm_tests::program("swarm")?
        .args(["credentials", "--hosts"])
        .arg(&layout)
        .output()?;
    assert!(made.status.success(), "{made:?}");
    let swarm = swarm_tests::unique_swarm_id("cp");
    let run = (swarm.as_str(), layout.as_path(), dir.path());
    let plan = plan.to_string_lossy().into_owned();
    let args = [
        "--realtime",
        "--duration",
        "9",
        "--respawn",
        "--faults",
        &plan,
    ];
    let mut a = launch_host(run, "a", net.netns(0), &args)?;
    let mut b = launch_host(run, "b", net.netns(1), &args)?;
    let (out_a, out_b) = both_end_well(&mut a, &mut b)?;
    let faults = |host: &str| -> anyhow::Result<Vec<String>> {
        let s = summary_of(&dir.path().join(host))?;
        Ok(s["faults"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|f| f.as_str().map(str::to_string))
            .collect())
    };
    let (on_a, on_b) = (faults("a")?, faults("b")?);
    // host b carries out both lines, its own cut and the kill of its robot; host a neither
    let did = |all: &[String], what: &str| all.iter().any(|f| f.starts_with(what));
    assert!(
        did(&on_b, "fault: cut host b") && did(&on_b, "fault: heal host b"),
        "{on_b:?}\n{out_b}"
    );
    assert!(did(&on_b, "fault: kill robot-3"), "{on_b:?}\n{out_b}");
    assert!(
        !on_a.iter().any(|f| f.starts_with("fault")),
        "{on_a:?}\n{out_a}"
    );
    let link_up = std::process::Command::new("ip")
        .args(["-n", net.netns(1), "-o", "link", "show", "up"])
        .output()?;
    let up = String::from_utf8_lossy(&link_up.stdout);
    assert!(
        up.lines().count() >= 2,
        "host b's links after the run: {up}"
    );
    Ok(())
}

#[test]
fn a_killed_gateway_is_restarted_and_its_host_rejoins() -> anyhow::Result<()> {
    let (left, back) = fault_and_heal(
        "gwkill",
        |two| {
            two.host(1)
                .kill_gateway()
                .map(|_| ())
                .context("host b's gateway")
        },
        |two| {
            let ended = two.host(1).restart_gateway_if_dead()?;
            anyhow::ensure!(ended.is_some(), "the dead gateway was not found");
            Ok(())
        },
    )?;
    eprintln!(
        "host b's gateway killed: the rest went on in {left:?}, one swarm {back:?} after its restart"
    );
    Ok(())
}

/// What a foreign host got when it knocked on host `a`'s gateway from host `b`'s network,
/// showing `credentials` (`--ca`, `--cert`, `--key` and files), over `protocol`, listening on
/// the swarm's keys and putting on `put` for two seconds: (peers, samples).
fn knock(
    two: &HostSwarm,
    protocol: &str,
    credentials: &[(&str, std::path::PathBuf)],
    put: &str,
) -> anyhow::Result<(u64, u64)> {
    let endpoint = format!("{protocol}/{}:7447", two.net().address(0));
    let mut cmd = std::process::Command::new("ip");
    cmd.args(["netns", "exec", two.net().netns(1)])
        .arg(swarm_tests::bin_dir()?.join("foreign-host"))
        .args(["--connect", &endpoint, "--for-ms", "2000"])
        .args(["--listen", &format!("cirba/{}/**", two.swarm())])
        .args(["--put", put]);
    for (flag, file) in credentials {
        cmd.arg(format!("--{flag}")).arg(file);
    }
    let out = cmd.output()?;
    anyhow::ensure!(out.status.success(), "foreign-host: {out:?}");
    let got: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    Ok((
        got["peers"].as_u64().unwrap_or(u64::MAX),
        got["samples"].as_u64().unwrap_or(u64::MAX),
    ))
}

#[test]
fn a_host_without_the_swarms_credentials_is_refused_and_the_refusal_logged() -> anyhow::Result<()> {
    let mut two = HostSwarm::start("trust", REALTIME, &[1, 2])?;
    let robots = two.config().swarm.robots;
    let mut observer = Observer::attach(two.host(0).namespace(), robots)?;
    until_roster(&mut observer, &[1, 2, 3], Duration::from_secs(30))?;
    let own = two.credentials();
    let scratch = swarm_tests::Scratch::new("strangers")?;
    let layout = swarm_config::HostLayout::from_toml(
        &two.net().layout(&[vec![1, 2], vec![3]]),
        "hosts.toml",
        robots,
    )?;
    let strangers = scratch.path().join("other");
    swarm_credentials::SwarmCredentials::make("other", &layout)?.write(&strangers)?;
    let (swarm, ca) = (two.swarm().to_string(), ("ca", own.join("ca.pem")));
    let beat = |host: &str| format!("cirba/{swarm}/{host}/group/heartbeat");
    let attempts = [
        ("plain TCP", "tcp", vec![]),
        ("no certificate", "quic", vec![ca.clone()]),
        (
            "another authority's certificate",
            "quic",
            vec![
                ca.clone(),
                ("cert", strangers.join("b.pem")),
                ("key", strangers.join("b.key")),
            ],
        ),
    ];
    for (what, protocol, shown) in &attempts {
        let got = knock(&two, protocol, shown, &beat("a"))?;
        assert_eq!(got, (0, 0), "{what}: a session, or samples");
    }
    // the same foreign host with host b's own credentials is let in, and hears the swarm: so
    // the refusals above were refusals; it may speak as host b, never as host a
    let as_b = [ca, ("cert", own.join("b.pem")), ("key", own.join("b.key"))];
    let (peers, samples) = knock(&two, "quic", &as_b, &beat("a"))?;
    assert!(
        peers >= 1 && samples > 0,
        "with b's credentials: {peers} peers, {samples} samples"
    );
    knock(&two, "quic", &as_b, &beat("b"))?;
    std::thread::sleep(Duration::from_millis(200));
    let log = two.log_of(0, "gateway-a");
    let refusals: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("refused a peer"))
        .collect();
    assert!(
        refusals.len() >= 2,
        "{} refusals logged:\n{log}",
        refusals.len()
    );
    eprintln!("host a's gateway logged: {}", refusals[0]);
    let forged = |from: &str| {
        log.lines()
            .filter(|l| l.contains("refused a sample") && l.contains(&format!("from={from}")))
            .count()
    };
    assert_eq!(forged("a"), 0, "a put under host a's name crossed:\n{log}");
    assert!(
        forged("b") > 0,
        "a put under host b's name was not seen:\n{log}"
    );
    // and the swarm went on deciding, all three
    until_roster(&mut observer, &[1, 2, 3], Duration::from_secs(10))?;
    Ok(())
}
