//! Where a swarm's processes run when it spans machines: every host by name, the address its
//! gateway listens on, the robots it runs, and the one host that runs the world.
//!
//! ```toml
//! [[host]]
//! name = "a"
//! address = "10.77.0.1"
//! robots = [1, 2]
//! world = true
//!
//! [[host]]
//! name = "b"
//! address = "10.77.0.2"
//! robots = [3]
//! ```

use std::net::IpAddr;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::ConfigError;
use crate::validate::invalid;

/// Longest host name: it becomes part of the host's namespace id, after the swarm id.
pub const MAX_HOST_NAME_LEN: usize = 6;

/// The port a gateway listens on unless its host names another.
pub const DEFAULT_GATEWAY_PORT: u16 = 7447;

/// One machine of a swarm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HostEntry {
    /// Its name: 1 to [`MAX_HOST_NAME_LEN`] characters of a-z and 0-9.
    pub name: String,
    /// The address its gateway listens on, and the others reach it at.
    pub address: IpAddr,
    /// The port its gateway listens on.
    #[serde(default = "default_port")]
    pub port: u16,
    /// The robots it runs.
    #[serde(default)]
    pub robots: Vec<u16>,
    /// Whether it runs the world.
    #[serde(default)]
    pub world: bool,
}

fn default_port() -> u16 {
    DEFAULT_GATEWAY_PORT
}

impl HostEntry {
    /// The Zenoh endpoint of its gateway over plain TCP: `tcp/<address>:<port>`.
    pub fn endpoint(&self) -> String {
        self.endpoint_over("tcp")
    }

    /// The Zenoh endpoint of its gateway over `protocol` (`tcp`, `tls`).
    pub fn endpoint_over(&self, protocol: &str) -> String {
        match self.address {
            IpAddr::V4(a) => format!("{protocol}/{a}:{}", self.port),
            IpAddr::V6(a) => format!("{protocol}/[{a}]:{}", self.port),
        }
    }

    /// Whether it runs robot `robot`.
    pub fn runs(&self, robot: u16) -> bool {
        self.robots.contains(&robot)
    }
}

/// Every host of a swarm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HostLayout {
    /// The hosts, in the order they were given.
    pub host: Vec<HostEntry>,
}

impl HostLayout {
    /// Reads a layout from `path`; see [`HostLayout::from_toml`].
    pub fn load(path: &Path, robots: u16) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|cause| ConfigError::Read {
            path: path.to_path_buf(),
            cause,
        })?;
        Self::from_toml(&text, &path.display().to_string(), robots)
    }

    /// Parses a layout from `text` (named `origin` in errors) for a swarm of `robots`, and
    /// checks it: every robot on exactly one host, one host with the world, names and
    /// endpoints that tell the hosts apart.
    pub fn from_toml(text: &str, origin: &str, robots: u16) -> Result<Self, ConfigError> {
        let layout: HostLayout = toml::from_str(text).map_err(|e| ConfigError::Syntax {
            origin: origin.to_string(),
            message: e.to_string(),
        })?;
        layout.check(robots).map_err(|e| e.with_origin(origin))?;
        Ok(layout)
    }

    /// Checks the layout for a swarm of `robots`.
    pub fn check(&self, robots: u16) -> Result<(), ConfigError> {
        if self.host.is_empty() {
            return Err(invalid("host", "[]", "must name at least one host"));
        }
        for (i, h) in self.host.iter().enumerate() {
            check_host(i, h, &self.host[..i])?;
        }
        let worlds = self.host.iter().filter(|h| h.world).count();
        if worlds != 1 {
            return Err(invalid(
                "host[].world",
                worlds,
                "hosts run the world: exactly one must",
            ));
        }
        for robot in 1..=robots {
            let on: Vec<&str> = self
                .host
                .iter()
                .filter(|h| h.runs(robot))
                .map(|h| h.name.as_str())
                .collect();
            if on.len() != 1 {
                return Err(invalid(
                    "host[].robots",
                    format!("robot {robot} on {on:?}"),
                    "must place every robot of the swarm on exactly one host",
                ));
            }
        }
        Ok(())
    }

    /// The host named `name`.
    pub fn get(&self, name: &str) -> Option<&HostEntry> {
        self.host.iter().find(|h| h.name == name)
    }

    /// The host that runs robot `robot`.
    pub fn host_of(&self, robot: u16) -> Option<&HostEntry> {
        self.host.iter().find(|h| h.runs(robot))
    }

    /// The host that runs the world.
    pub fn world_host(&self) -> Option<&HostEntry> {
        self.host.iter().find(|h| h.world)
    }
}

fn check_host(i: usize, h: &HostEntry, before: &[HostEntry]) -> Result<(), ConfigError> {
    let field = |f: &str| format!("host[{i}].{f}");
    let name_ok = !h.name.is_empty()
        && h.name.len() <= MAX_HOST_NAME_LEN
        && h.name
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit());
    if !name_ok {
        return Err(invalid(
            &field("name"),
            format!("{:?}", h.name),
            format!("must be 1 to {MAX_HOST_NAME_LEN} characters of a-z and 0-9"),
        ));
    }
    if before.iter().any(|b| b.name == h.name) {
        return Err(invalid(&field("name"), &h.name, "names a host twice"));
    }
    if before.iter().any(|b| b.endpoint() == h.endpoint()) {
        return Err(invalid(
            &field("address"),
            h.endpoint(),
            "is another host's endpoint too",
        ));
    }
    if h.port == 0 {
        return Err(invalid(&field("port"), 0, "must be a port to listen on"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO: &str = "[[host]]\nname = \"a\"\naddress = \"10.77.0.1\"\nrobots = [1, 2]\nworld = true\n\n[[host]]\nname = \"b\"\naddress = \"10.77.0.2\"\nrobots = [3]\n";

    #[test]
    fn a_layout_reads_as_written() {
        let l = HostLayout::from_toml(TWO, "hosts.toml", 3).unwrap();
        assert_eq!(l.host.len(), 2);
        assert_eq!(l.world_host().map(|h| h.name.as_str()), Some("a"));
        assert_eq!(l.host_of(3).map(|h| h.name.as_str()), Some("b"));
        assert_eq!(
            l.get("b").map(HostEntry::endpoint).as_deref(),
            Some("tcp/10.77.0.2:7447")
        );
    }

    #[test]
    fn a_bad_layout_is_refused_naming_the_field() {
        let cases = [
            (TWO.replace("robots = [3]", "robots = []"), "host[].robots"),
            (
                TWO.replace("robots = [3]", "robots = [2, 3]"),
                "host[].robots",
            ),
            (TWO.replace("world = true", ""), "host[].world"),
            (TWO.replace("name = \"b\"", "name = \"a\""), "host[1].name"),
            (
                TWO.replace("name = \"b\"", "name = \"B-1\""),
                "host[1].name",
            ),
            (TWO.replace("10.77.0.2", "10.77.0.1"), "host[1].address"),
        ];
        for (text, field) in cases {
            let e = HostLayout::from_toml(&text, "hosts.toml", 3).unwrap_err();
            assert!(
                matches!(&e, ConfigError::Invalid { field: f, origin, .. } if f == field && origin == "hosts.toml"),
                "{field}: {e}"
            );
        }
        let e = HostLayout::from_toml("[[host]]\nname = \"a\"\naddress = \"nowhere\"\n", "h", 1)
            .unwrap_err();
        assert!(matches!(e, ConfigError::Syntax { .. }), "{e}");
        let e = HostLayout::from_toml(&format!("{TWO}colour = 1\n"), "h", 3).unwrap_err();
        assert!(matches!(e, ConfigError::Syntax { .. }), "{e}");
    }
}
