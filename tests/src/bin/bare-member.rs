//! One member of a bare relay over the swarm's own services and through the same gateways as
//! the swarm: it holds a robot's identity on its host and does nothing but pass frames on, so
//! that a hop between hosts costs what the transport and the gateways cost, and no robot's
//! work. The first member sends a relay frame to the next every period, each passes it on,
//! and the last (the pivot) broadcasts; every frame carries its sender's send time.
//!
//! `bare-member --swarm ID --host NAME --robot N --robots R --next M|0 --first 1|0
//!               --followers 1,2 --rounds K --rate HZ`
//! prints one JSON line: `{"robot":N,"relay_in_us":{..},"broadcast_in_us":{..}}`, the time
//! from the sender's send to this member's receipt, p50 and p99 (after the first 50 rounds).

use std::collections::HashMap;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use ipc_types::messages::{GroupBroadcast, RelayFrame, WireBytes};
use ipc_types::process::monotonic_ns;
use ipc_types::services::{self, Receiver, Sender, ServiceLimits, WakeNotifier};
use ipc_types::{Namespace, host_namespace_id, robot_process};

/// Rounds left out of the figures: the gateways are still meeting the identities.
const WARM_UP: u64 = 50;

struct Member {
    robot: u16,
    first: bool,
    relay_in: Option<Receiver<RelayFrame>>,
    relay_out: Option<(Sender<RelayFrame>, WakeNotifier)>,
    broadcast_out: Option<(Sender<GroupBroadcast>, Vec<WakeNotifier>)>,
    broadcast_in: Option<Receiver<GroupBroadcast>>,
    relay_us: Vec<f64>,
    broadcast_us: Vec<f64>,
}

fn zeroed<T: WireBytes>() -> anyhow::Result<T> {
    T::from_wire_bytes(&vec![0u8; std::mem::size_of::<T>()]).context("a zeroed message")
}

impl Member {
    /// Sends round `round` on: to the next member, or as the pivot's broadcast.
    fn pass_on(&self, round: u64) -> anyhow::Result<()> {
        if let Some((tx, wake)) = &self.relay_out {
            let mut f: RelayFrame = zeroed()?;
            (f.from, f.round, f.tick) = (self.robot, round, monotonic_ns());
            tx.send_copy(f)?;
            wake.notify()?;
        }
        if let Some((tx, wakes)) = &self.broadcast_out {
            let mut b: GroupBroadcast = zeroed()?;
            (b.pivot, b.round, b.tick) = (self.robot, round, monotonic_ns());
            tx.send_copy(b)?;
            for w in wakes {
                w.notify()?;
            }
        }
        Ok(())
    }

    /// Takes what arrived; the rounds it passes on, and the last broadcast round heard.
    fn take(&mut self) -> anyhow::Result<(Vec<u64>, Option<u64>)> {
        let now = monotonic_ns();
        let since = |sent: u64| now.saturating_sub(sent) as f64 / 1e3;
        let mut relayed = Vec::new();
        if let Some(rx) = &self.relay_in {
            while let Some(f) = rx.receive()? {
                if f.round >= WARM_UP {
                    self.relay_us.push(since(f.tick));
                }
                relayed.push(f.round);
            }
        }
        let mut heard = None;
        if let Some(rx) = &self.broadcast_in {
            while let Some(b) = rx.receive()? {
                if b.round >= WARM_UP {
                    self.broadcast_us.push(since(b.tick));
                }
                heard = Some(b.round);
            }
        }
        Ok((relayed, heard))
    }
}

fn percentiles(v: &mut [f64]) -> String {
    v.sort_by(f64::total_cmp);
    let at = |p: f64| {
        v.get(((v.len().max(1) - 1) as f64 * p).round() as usize)
            .copied()
    };
    match (at(0.5), at(0.99)) {
        (Some(p50), Some(p99)) => {
            format!("{{\"n\":{},\"p50\":{p50:.1},\"p99\":{p99:.1}}}", v.len())
        }
        _ => "null".to_string(),
    }
}

fn number<T: std::str::FromStr>(args: &HashMap<String, String>, name: &str) -> anyhow::Result<T> {
    args.get(name)
        .and_then(|v| v.parse().ok())
        .with_context(|| format!("--{name} needs a number"))
}

fn run(args: &HashMap<String, String>) -> anyhow::Result<String> {
    let swarm = args.get("swarm").context("--swarm ID")?;
    let host = args.get("host").context("--host NAME")?;
    let (robot, robots): (u16, u16) = (number(args, "robot")?, number(args, "robots")?);
    let (next, rounds, rate): (u16, u64, f64) = (
        number(args, "next")?,
        number(args, "rounds")?,
        number(args, "rate")?,
    );
    let first = number::<u8>(args, "first")? == 1;
    let followers: Vec<u16> = args
        .get("followers")
        .map(|f| f.split(',').filter_map(|n| n.parse().ok()).collect())
        .unwrap_or_default();
    let ns = Namespace::new(&host_namespace_id(swarm, host))?;
    ns.adopt_as_global()?;
    let process = robot_process(robot);
    let _identity = ns.lock_process(&process)?;
    let node = ns.create_node(&process)?;
    let limits = ServiceLimits::for_swarm(robots);
    let listener = services::listener(&services::wake(&node, &limits, &process)?)?;
    let notifier =
        |to: u16| services::notifier(&services::wake(&node, &limits, &robot_process(to))?);
    let pivot = next == 0;
    let mut m = Member {
        robot,
        first,
        relay_in: (!first)
            .then(|| services::receiver(&services::relay(&node, &limits, robot)?))
            .transpose()?,
        relay_out: match pivot {
            true => None,
            false => Some((
                services::sender(&services::relay(&node, &limits, next)?)?,
                notifier(next)?,
            )),
        },
        broadcast_out: match pivot {
            true => Some((
                services::sender(&services::broadcast(&node, &limits)?)?,
                followers
                    .iter()
                    .map(|&f| notifier(f))
                    .collect::<Result<_, _>>()?,
            )),
            false => None,
        },
        broadcast_in: (!pivot)
            .then(|| services::receiver(&services::broadcast(&node, &limits)?))
            .transpose()?,
        relay_us: Vec::new(),
        broadcast_us: Vec::new(),
    };
    let period = Duration::from_secs_f64(1.0 / rate);
    let (mut sent, mut due, mut last_heard) = (0u64, Instant::now(), Instant::now());
    loop {
        services::wait_on_listener(&listener, Duration::from_micros(500))?;
        let (relayed, heard) = m.take()?;
        for round in relayed {
            m.pass_on(round)?;
            last_heard = Instant::now();
        }
        if heard.is_some() {
            last_heard = Instant::now();
        }
        if m.first && sent < rounds && Instant::now() >= due {
            m.pass_on(sent)?;
            sent += 1;
            due += period;
        }
        let done = heard.is_some_and(|r| r + 1 >= rounds) && (!m.first || sent >= rounds);
        if done || last_heard.elapsed() > Duration::from_secs(5) {
            break;
        }
    }
    Ok(format!(
        "{{\"robot\":{robot},\"relay_in_us\":{},\"broadcast_in_us\":{}}}",
        percentiles(&mut m.relay_us),
        percentiles(&mut m.broadcast_us)
    ))
}

fn main() -> ExitCode {
    let args = match swarm_tests::parse_flags(std::env::args().skip(1)) {
        Ok(args) => args,
        Err(e) => {
            eprintln!("bare-member: {e}");
            return ExitCode::from(2);
        }
    };
    match run(&args) {
        Ok(line) => {
            println!("{line}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("bare-member: {e:#}");
            ExitCode::FAILURE
        }
    }
}
