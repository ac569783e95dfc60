//! Several hosts on one machine: network namespaces joined by veth pairs, and a swarm laid
//! out over them. Everything made here is removed when dropped, also when a test fails.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};

use anyhow::{Context, bail};
use formation::RobotId;
use supervisor::run_dir::RunDir;
use supervisor::supervise::{HostPart, Programs, RunningSwarm, SwarmSpec};
use swarm_config::{HostLayout, SwarmConfig};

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

/// Two hosts, `a` and `b`: network namespaces with an address each, joined by a veth pair.
pub struct TwoHosts {
    names: [String; 2],
    addresses: [String; 2],
    link: [String; 2],
}

impl TwoHosts {
    /// Makes the two namespaces and their link (as root).
    pub fn new() -> anyhow::Result<Self> {
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let id = (std::process::id() % 10_000) * 16 + n % 16;
        let names = [format!("cirba-{id}-a"), format!("cirba-{id}-b")];
        let link = [format!("cva{id}"), format!("cvb{id}")];
        let net = format!("10.{}.{}", 100 + id % 100, (id / 100) % 250);
        let addresses = [format!("{net}.1"), format!("{net}.2")];
        let hosts = Self {
            names,
            addresses,
            link,
        };
        // a half-made pair is removed by the drop, as a whole one is
        for name in &hosts.names {
            ip(&["netns", "add", name])?;
            ip(&["-n", name, "link", "set", "lo", "up"])?;
        }
        let [a, b] = &hosts.link;
        ip(&["link", "add", a, "type", "veth", "peer", "name", b])?;
        for i in 0..2 {
            let (dev, ns, addr) = (&hosts.link[i], &hosts.names[i], &hosts.addresses[i]);
            ip(&["link", "set", dev, "netns", ns])?;
            ip(&["-n", ns, "addr", "add", &format!("{addr}/24"), "dev", dev])?;
            ip(&["-n", ns, "link", "set", dev, "up"])?;
        }
        Ok(hosts)
    }

    /// The network namespace of host `i` (0 is `a`).
    pub fn netns(&self, i: usize) -> &str {
        &self.names[i]
    }

    /// The address of host `i`.
    pub fn address(&self, i: usize) -> &str {
        &self.addresses[i]
    }

    /// Cuts the link (`up = false`) or heals it, on host `i`'s side.
    pub fn set_link(&self, i: usize, up: bool) -> anyhow::Result<()> {
        let state = if up { "up" } else { "down" };
        ip(&["-n", &self.names[i], "link", "set", &self.link[i], state])
    }
}

impl Drop for TwoHosts {
    fn drop(&mut self) {
        for name in &self.names {
            let _ = ip(&["netns", "del", name]);
        }
    }
}

/// A swarm laid out over [`TwoHosts`]: host `a` runs the world and the robots `on_a`, host
/// `b` the rest, each host with its own namespace, supervisor and gateway.
pub struct HostSwarm {
    // declared first, so that the processes end before the namespaces and the directory go
    hosts_running: Vec<RunningSwarm>,
    layout: HostLayout,
    config: SwarmConfig,
    dir: Scratch,
    net: TwoHosts,
}

impl HostSwarm {
    /// Starts a swarm of `overlay` over two new hosts, robots `on_a` on host `a`.
    pub fn start(tag: &str, overlay: &str, on_a: &[u16]) -> anyhow::Result<Self> {
        let config = SwarmConfig::from_toml(overlay, "the test's configuration")?;
        let net = TwoHosts::new()?;
        let dir = Scratch::new(tag)?;
        let run = RunDir::at(dir.path());
        run.prepare(&config)?;
        let on_b: Vec<u16> = (1..=config.swarm.robots)
            .filter(|r| !on_a.contains(r))
            .collect();
        let text = format!(
            "[[host]]\nname = \"a\"\naddress = \"{}\"\nrobots = {on_a:?}\nworld = true\n\n[[host]]\nname = \"b\"\naddress = \"{}\"\nrobots = {on_b:?}\n",
            net.address(0),
            net.address(1)
        );
        let hosts_file = dir.path().join("hosts.toml");
        std::fs::write(&hosts_file, &text)?;
        let layout = HostLayout::from_toml(&text, "hosts.toml", config.swarm.robots)?;
        let swarm = unique_swarm_id(&tag[..tag.len().min(3)]);
        let mut hosts_running = Vec::new();
        for (i, name) in ["a", "b"].into_iter().enumerate() {
            let entry = layout.get(name).context("a host of the layout")?;
            let robots = entry
                .robots
                .iter()
                .map(|&r| RobotId::new(r))
                .collect::<Result<_, _>>()?;
            let host_dir = run.path().join(format!("host-{name}"));
            let host_run = RunDir::at(&host_dir);
            host_run.prepare(&config)?;
            let base = host_run.spec(&swarm, config.swarm.robots, Some(run.state()));
            let spec = SwarmSpec {
                env: vec![("RUST_LOG".to_string(), "info".to_string())],
                record: entry.world.then(|| run.recording()),
                report: entry.world.then(|| run.world_report()),
                host: Some(HostPart {
                    name: name.to_string(),
                    hosts: hosts_file.clone(),
                    world: entry.world,
                    robots,
                    netns: Some(net.netns(i).to_string()),
                }),
                ..base
            };
            hosts_running.push(RunningSwarm::join_hosts(
                Programs::in_dir(&bin_dir()?)?,
                spec,
            )?);
        }
        // every host's gateway up before any robot: as a launch on each host does
        for host in &mut hosts_running {
            host.await_joined(std::time::Duration::from_secs(30))?;
        }
        for host in &mut hosts_running {
            host.start_here()?;
        }
        Ok(Self {
            hosts_running,
            layout,
            config,
            dir,
            net,
        })
    }

    /// The processes of host `i` (0 is `a`).
    pub fn host(&mut self, i: usize) -> &mut RunningSwarm {
        &mut self.hosts_running[i]
    }

    /// The layout.
    pub fn layout(&self) -> &HostLayout {
        &self.layout
    }

    /// The configuration every process loaded.
    pub fn config(&self) -> &SwarmConfig {
        &self.config
    }

    /// The hosts.
    pub fn net(&self) -> &TwoHosts {
        &self.net
    }

    /// The run directory (the recording is written here by host `a`'s world).
    pub fn dir(&self) -> &Path {
        self.dir.path()
    }

    /// The recording's path.
    pub fn recording(&self) -> PathBuf {
        RunDir::at(self.dir.path()).recording()
    }

    /// Every log of both hosts, for failure messages.
    pub fn logs(&self) -> String {
        let mut out = String::new();
        for host in ["a", "b"] {
            let logs = RunDir::at(self.dir.path().join(format!("host-{host}"))).logs();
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
}
