//! Zenoh's own ping-pong between two hosts, the floor under a relay hop across hosts: the
//! same session settings as a gateway's (peer mode, express, real-time priority, blocking
//! congestion control), the same link (QUIC with mutual TLS, or TCP), a payload of a relay
//! frame's size, and nothing of the swarm's.
//!
//! `zenoh-pingpong pong --listen ENDPOINT [--ca F --cert F --key F]` answers until killed;
//! `zenoh-pingpong ping --connect ENDPOINT [--ca F --cert F --key F] [--count N] [--rate HZ]`
//! prints one JSON line: `{"count":N,"one_way_us":{"p50":..,"p99":..,"max":..}}`, one way
//! being half of each round trip.

use std::collections::HashMap;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use ipc_types::messages::RelayFrame;
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority};

const PING: &str = "cirba-floor/ping";
const PONG: &str = "cirba-floor/pong";

fn put(session: &zenoh::Session, key: &str, bytes: Vec<u8>) {
    let _ = session
        .put(key, bytes)
        .express(true)
        .priority(Priority::RealTime)
        .congestion_control(CongestionControl::Block)
        .wait();
}

fn pong(args: &HashMap<String, String>) -> Result<(), String> {
    let session = zenoh::open(swarm_tests::fixture_peer(args, true)?)
        .wait()
        .map_err(|e| e.to_string())?;
    let answers = session.clone();
    session
        .declare_subscriber(PING)
        .callback(move |s| put(&answers, PONG, s.payload().to_bytes().into_owned()))
        .background()
        .wait()
        .map_err(|e| e.to_string())?;
    loop {
        std::thread::park();
    }
}

fn ping(args: &HashMap<String, String>) -> Result<String, String> {
    let count: usize = args
        .get("count")
        .and_then(|c| c.parse().ok())
        .unwrap_or(2000);
    let rate: f64 = args
        .get("rate")
        .and_then(|r| r.parse().ok())
        .unwrap_or(100.0);
    let session = zenoh::open(swarm_tests::fixture_peer(args, false)?)
        .wait()
        .map_err(|e| e.to_string())?;
    let pongs = session
        .declare_subscriber(PONG)
        .wait()
        .map_err(|e| e.to_string())?;
    let payload = vec![0u8; std::mem::size_of::<RelayFrame>()];
    // until the far side answers: its subscriber may not be known here yet
    let start = Instant::now();
    loop {
        put(&session, PING, payload.clone());
        if pongs
            .recv_timeout(Duration::from_millis(100))
            .ok()
            .flatten()
            .is_some()
        {
            break;
        }
        if start.elapsed() > Duration::from_secs(30) {
            return Err("no pong within 30 s".to_string());
        }
    }
    let mut one_way = Vec::with_capacity(count);
    let period = Duration::from_secs_f64(1.0 / rate);
    for _ in 0..count {
        let sent = Instant::now();
        put(&session, PING, payload.clone());
        match pongs.recv_timeout(Duration::from_secs(2)) {
            Ok(Some(_)) => one_way.push(sent.elapsed().as_secs_f64() * 1e6 / 2.0),
            _ => return Err("a pong was lost".to_string()),
        }
        std::thread::sleep(period.saturating_sub(sent.elapsed()));
    }
    one_way.sort_by(f64::total_cmp);
    let at = |p: f64| one_way[((one_way.len() - 1) as f64 * p).round() as usize];
    Ok(format!(
        "{{\"count\":{},\"one_way_us\":{{\"p50\":{:.1},\"p99\":{:.1},\"max\":{:.1}}}}}",
        one_way.len(),
        at(0.5),
        at(0.99),
        at(1.0)
    ))
}

fn main() -> ExitCode {
    let mut it = std::env::args().skip(1);
    let role = it.next().unwrap_or_default();
    let args = match swarm_tests::parse_flags(it) {
        Ok(args) => args,
        Err(e) => {
            eprintln!("zenoh-pingpong: {e}");
            return ExitCode::from(2);
        }
    };
    let done = match role.as_str() {
        "pong" => pong(&args).map(|()| String::new()),
        "ping" => ping(&args),
        other => Err(format!("`{other}` is neither ping nor pong")),
    };
    match done {
        Ok(line) => {
            println!("{line}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("zenoh-pingpong: {e}");
            ExitCode::FAILURE
        }
    }
}
