//! Several hosts on one machine: network namespaces joined by veth pairs, and a swarm laid
//! out over them. Everything made here is removed when dropped, also when a test fails.

use std::path::PathBuf;
use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};

use anyhow::{Context, bail};
use supervisor::run_dir::RunDir;
use supervisor::supervise::{HostPart, Programs, RunningSwarm, SwarmSpec};
use swarm_config::{HostLayout, SwarmConfig};
use swarm_credentials::SwarmCredentials;

use crate::{Scratch, bin_dir, unique_swarm_id};

static NEXT: AtomicU32 = AtomicU32::new(0);

fn ip(args: &[&str]) -> anyhow::Result<()> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .context("running `ip` (iproute2)")?;
    if !out.status.success() {
        bail!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(())
}

/// The names of the hosts of the tests: `a`, `b`, `c`, …
const NAMES: [&str; 6] = ["a", "b", "c", "d", "e", "f"];

/// Hosts `a`, `b`, …: network namespaces with an address each, each joined by a veth pair to
/// one bridge, as machines on one switch.
pub struct Hosts {
    names: Vec<String>,
    addresses: Vec<String>,
    /// Each host's end of its veth pair, inside its namespace.
    link: Vec<String>,
    bridge: String,
}

impl Hosts {
    /// Makes `n` (1 to 6) namespaces, their links and the bridge (as root).
    pub fn new(n: usize) -> anyhow::Result<Self> {
        anyhow::ensure!((1..=NAMES.len()).contains(&n), "1 to {} hosts", NAMES.len());
        let k = NEXT.fetch_add(1, Ordering::Relaxed);
        let id = (std::process::id() % 10_000) * 16 + k % 16;
        let net = format!("10.{}.{}", 100 + id % 100, (id / 100) % 250);
        let hosts = Self {
            names: NAMES[..n]
                .iter()
                .map(|h| format!("cirba-{id}-{h}"))
                .collect(),
            addresses: (1..=n).map(|i| format!("{net}.{i}")).collect(),
            link: (0..n).map(|i| format!("cv{id}{i}")).collect(),
            bridge: format!("cbr{id}"),
        };
        // what is half made is removed by the drop, as the whole is
        ip(&["link", "add", &hosts.bridge, "type", "bridge"])?;
        ip(&["link", "set", &hosts.bridge, "up"])?;
        for i in 0..n {
            hosts.join(i, id)?;
        }
        Ok(hosts)
    }

    fn join(&self, i: usize, id: u32) -> anyhow::Result<()> {
        let (ns, dev, addr) = (&self.names[i], &self.link[i], &self.addresses[i]);
        let port = format!("cb{id}{i}");
        ip(&["netns", "add", ns])?;
        ip(&["-n", ns, "link", "set", "lo", "up"])?;
        ip(&["link", "add", dev, "type", "veth", "peer", "name", &port])?;
        ip(&["link", "set", &port, "master", &self.bridge])?;
        ip(&["link", "set", &port, "up"])?;
        ip(&["link", "set", dev, "netns", ns])?;
        ip(&["-n", ns, "addr", "add", &format!("{addr}/24"), "dev", dev])?;
        ip(&["-n", ns, "link", "set", dev, "up"])
    }

    fn count(&self) -> usize {
        self.names.len()
    }

    /// The network namespace of host `i` (0 is `a`).
    pub fn netns(&self, i: usize) -> &str {
        &self.names[i]
    }

    /// The address of host `i`.
    pub fn address(&self, i: usize) -> &str {
        &self.addresses[i]
    }

    /// The layout of a swarm over these hosts: host `a` runs the world and the robots
    /// `robots_on[0]`, host `b` `robots_on[1]`, and so on.
    pub fn layout(&self, robots_on: &[Vec<u16>]) -> String {
        robots_on
            .iter()
            .enumerate()
            .map(|(i, robots)| {
                let world = if i == 0 { "world = true\n" } else { "" };
                format!(
                    "[[host]]\nname = \"{}\"\naddress = \"{}\"\nrobots = {robots:?}\n{world}\n",
                    NAMES[i],
                    self.address(i)
                )
            })
            .collect()
    }

    /// Cuts host `i` off (`up = false`) or heals its link.
    pub fn set_link(&self, i: usize, up: bool) -> anyhow::Result<()> {
        let state = if up { "up" } else { "down" };
        ip(&["-n", &self.names[i], "link", "set", &self.link[i], state])
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        // deleting a namespace deletes its veth, and with it the peer on the bridge
        for name in &self.names {
            let _ = ip(&["netns", "del", name]);
        }
        let _ = ip(&["link", "del", &self.bridge]);
    }
}

/// A swarm laid out over [`Hosts`]: host `a` runs the world, each host its own robots, and
/// each has its own namespace, supervisor and gateway.
pub struct HostSwarm {
    // declared first, so that the processes end before the namespaces and the directory go
    hosts_running: Vec<RunningSwarm>,
    config: SwarmConfig,
    swarm: String,
    dir: Scratch,
    net: Hosts,
}

impl HostSwarm {
    /// Starts a swarm of `overlay` over two new hosts, robots `on_a` on host `a` (with the
    /// world) and the rest on host `b`.
    pub fn start(tag: &str, overlay: &str, on_a: &[u16]) -> anyhow::Result<Self> {
        let config = SwarmConfig::from_toml(overlay, "the test's configuration")?;
        let on_b: Vec<u16> = (1..=config.swarm.robots)
            .filter(|r| !on_a.contains(r))
            .collect();
        Self::start_over(tag, overlay, &[on_a.to_vec(), on_b])
    }

    /// Starts a swarm of `overlay` over one new host per entry of `robots_on`: host `a` runs
    /// the world and the robots `robots_on[0]`, host `b` `robots_on[1]`, and so on.
    pub fn start_over(tag: &str, overlay: &str, robots_on: &[Vec<u16>]) -> anyhow::Result<Self> {
        let mut swarm = Self::join_over(tag, overlay, robots_on)?;
        for host in &mut swarm.hosts_running {
            host.start_here()?;
        }
        Ok(swarm)
    }

    /// The hosts of [`HostSwarm::start_over`] with their gateways joined, and no world and no
    /// robot started: for processes of the caller's own that stand in the robots' places.
    pub fn join_over(tag: &str, overlay: &str, robots_on: &[Vec<u16>]) -> anyhow::Result<Self> {
        let config = SwarmConfig::from_toml(overlay, "the test's configuration")?;
        let net = Hosts::new(robots_on.len())?;
        let dir = Scratch::new(tag)?;
        let run = RunDir::at(dir.path());
        run.prepare(&config)?;
        let text = net.layout(robots_on);
        let hosts_file = dir.path().join("hosts.toml");
        std::fs::write(&hosts_file, &text)?;
        let layout = HostLayout::from_toml(&text, "hosts.toml", config.swarm.robots)?;
        let credentials = dir.path().join("hosts.credentials");
        // the authority's name shows which run made them
        SwarmCredentials::make(tag, &layout)?.write(&credentials)?;
        let swarm = unique_swarm_id(&tag[..tag.len().min(3)]);
        let mut hosts_running = Vec::new();
        for (i, name) in NAMES[..net.count()].iter().copied().enumerate() {
            let entry = layout.get(name).context("a host of the layout")?;
            let netns = Some(net.netns(i).to_string());
            let part = HostPart::of(entry, hosts_file.clone(), netns, Some(credentials.clone()))?;
            let host_dir = run.path().join(format!("host-{name}"));
            let host_run = RunDir::at(&host_dir);
            host_run.prepare(&config)?;
            let base = host_run.spec(&swarm, config.swarm.robots, Some(run.state()));
            let spec = SwarmSpec {
                // HOST_TEST_LOG, when set, is every process's RUST_LOG (to see Zenoh's own
                // debug lines, say)
                env: vec![(
                    "RUST_LOG".to_string(),
                    std::env::var("HOST_TEST_LOG").unwrap_or_else(|_| "info".to_string()),
                )],
                record: entry.world.then(|| run.recording()),
                report: entry.world.then(|| run.world_report()),
                host: Some(part),
                ..base
            };
            hosts_running.push(RunningSwarm::join_hosts(
                Programs::in_dir(&bin_dir()?)?,
                spec,
            )?);
        }
        // every host's gateway up before any robot: as a launch on each host does
        for host in &mut hosts_running {
            host.await_joined(std::time::Duration::from_secs(30))
                .map_err(|e| anyhow::anyhow!("{e}\n{}", logs_of_hosts(dir.path(), net.count())))?;
        }
        Ok(Self {
            hosts_running,
            config,
            swarm,
            dir,
            net,
        })
    }

    /// The processes of host `i` (0 is `a`).
    pub fn host(&mut self, i: usize) -> &mut RunningSwarm {
        &mut self.hosts_running[i]
    }

    /// The configuration every process loaded.
    pub fn config(&self) -> &SwarmConfig {
        &self.config
    }

    /// The swarm id, the same on every host.
    pub fn swarm(&self) -> &str {
        &self.swarm
    }

    /// The layout every host's gateway reads.
    pub fn layout_file(&self) -> PathBuf {
        self.dir.path().join("hosts.toml")
    }

    /// The swarm's credentials, made for this run.
    pub fn credentials(&self) -> PathBuf {
        self.dir.path().join("hosts.credentials")
    }

    /// What process `process` of host `i` has logged so far.
    pub fn log_of(&self, i: usize, process: &str) -> String {
        let logs = RunDir::at(self.dir.path().join(format!("host-{}", NAMES[i]))).logs();
        std::fs::read_to_string(logs.join(format!("{process}.log"))).unwrap_or_default()
    }

    /// The hosts.
    pub fn net(&self) -> &Hosts {
        &self.net
    }

    /// The recording's path.
    pub fn recording(&self) -> PathBuf {
        RunDir::at(self.dir.path()).recording()
    }

    /// Every log of both hosts, for failure messages.
    pub fn logs(&self) -> String {
        logs_of_hosts(self.dir.path(), self.net.count())
    }
}

/// Every log of the first `count` hosts of the run in `dir`.
fn logs_of_hosts(dir: &std::path::Path, count: usize) -> String {
    let mut out = String::new();
    for host in &NAMES[..count] {
        let logs = RunDir::at(dir.join(format!("host-{host}"))).logs();
        let mut files: Vec<PathBuf> = std::fs::read_dir(&logs)
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .collect();
        files.sort();
        for f in files {
            let text = std::fs::read_to_string(&f).unwrap_or_default();
            out.push_str(&format!("--- host {host}: {}\n{text}", f.display()));
        }
    }
    out
}
