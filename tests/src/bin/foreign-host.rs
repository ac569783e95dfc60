//! A host nobody here wrote, knocking on a swarm's gateway: a bare Zenoh peer that dials an
//! endpoint with whatever credentials it is given, listens on a key, puts bytes on another,
//! and prints one JSON line of what it got: `{"peers":P,"samples":S}`.
//!
//! `foreign-host --connect ENDPOINT --listen KEYEXPR --put KEY --for-ms MS
//!                [--ca FILE] [--cert FILE --key FILE]`

use std::collections::HashMap;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use zenoh::Wait;

fn knock(args: &HashMap<String, String>) -> Result<(usize, u64), String> {
    let listen = args.get("listen").ok_or("--listen KEYEXPR")?.clone();
    let put = args.get("put").ok_or("--put KEY")?.clone();
    let for_ms: u64 = args
        .get("for-ms")
        .and_then(|m| m.parse().ok())
        .ok_or("--for-ms MS")?;
    let session = zenoh::open(swarm_tests::fixture_peer(args, false)?)
        .wait()
        .map_err(|e| e.to_string())?;
    let samples = Arc::new(AtomicU64::new(0));
    let counted = samples.clone();
    session
        .declare_subscriber(listen)
        // its own puts are not the swarm's
        .allowed_origin(zenoh::sample::Locality::Remote)
        .callback(move |_| {
            counted.fetch_add(1, Ordering::Relaxed);
        })
        .background()
        .wait()
        .map_err(|e| e.to_string())?;
    let end = Instant::now() + Duration::from_millis(for_ms);
    while Instant::now() < end {
        // bytes of no message's length: whoever takes them in can only refuse them
        let _ = session.put(&put, vec![0xA5u8; 5]).wait();
        std::thread::sleep(Duration::from_millis(20));
    }
    let peers = session.info().peers_zid().wait().count();
    Ok((peers, samples.load(Ordering::Relaxed)))
}

fn main() -> ExitCode {
    let args = match swarm_tests::parse_flags(std::env::args().skip(1)) {
        Ok(args) => args,
        Err(e) => {
            eprintln!("foreign-host: {e}");
            return ExitCode::from(2);
        }
    };
    match knock(&args) {
        Ok((peers, samples)) => {
            println!("{{\"peers\":{peers},\"samples\":{samples}}}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("foreign-host: {e}");
            ExitCode::FAILURE
        }
    }
}
