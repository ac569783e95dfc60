//! What crosses between hosts, and who may send it: the gateway's rules, without I/O.
//!
//! A gateway stands in, on its own host, for every identity the layout places elsewhere: it
//! holds their process locks and publishes their samples, so that the robots and the world of
//! its host take a remote peer's samples as they take a local one's. It sends out a local
//! sample only when the process that holds the identity it names published it and a peer on
//! another host needs it, and takes one in only from the host the layout puts that identity on.

use formation::RobotId;
use ipc_types::names::Service;
use ipc_types::{WORLD_PROCESS, robot_of_process, robot_process};
use swarm_config::HostLayout;

/// Whom a sample speaks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Identity {
    /// The world.
    World,
    /// A robot.
    Robot(RobotId),
}

impl Identity {
    /// Its process (and node) name: `world` or `robot-<id>`.
    pub fn process(self) -> String {
        match self {
            Identity::World => WORLD_PROCESS.to_string(),
            Identity::Robot(id) => robot_process(id.get()),
        }
    }

    /// The identity of process `name`.
    pub fn of_process(name: &str) -> Option<Self> {
        if name == WORLD_PROCESS {
            return Some(Identity::World);
        }
        robot_of_process(name)
            .and_then(|n| RobotId::new(n).ok())
            .map(Identity::Robot)
    }
}

/// A service that crosses hosts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Route {
    /// `world/sensors/<id>`.
    Sensors(RobotId),
    /// `robot/<id>/actuation`.
    Actuation(RobotId),
    /// `group/relay/<id>`.
    Relay(RobotId),
    /// `group/broadcast`.
    Broadcast,
    /// `group/heartbeat`.
    Heartbeat,
    /// `group/stats`.
    Stats,
    /// `world/notes`.
    Notes,
    /// `world/status`.
    Status,
}

impl Route {
    /// Every route of a swarm of `robots`.
    pub fn all(robots: u16) -> Vec<Route> {
        Service::all(robots)
            .into_iter()
            .filter_map(Route::of)
            .collect()
    }

    /// The route of a service of the swarm.
    fn of(service: Service) -> Option<Route> {
        let id = |n: u16| RobotId::new(n).ok();
        Some(match service {
            Service::Sensors(n) => Route::Sensors(id(n)?),
            Service::Actuation(n) => Route::Actuation(id(n)?),
            Service::Relay(n) => Route::Relay(id(n)?),
            Service::Broadcast => Route::Broadcast,
            Service::Heartbeat => Route::Heartbeat,
            Service::Stats => Route::Stats,
            Service::Notes => Route::Notes,
            Service::Status => Route::Status,
        })
    }

    /// Its service name, as [`ipc_types::names`] spells it.
    pub fn service(self) -> String {
        let service = match self {
            Route::Sensors(id) => Service::Sensors(id.get()),
            Route::Actuation(id) => Service::Actuation(id.get()),
            Route::Relay(id) => Service::Relay(id.get()),
            Route::Broadcast => Service::Broadcast,
            Route::Heartbeat => Service::Heartbeat,
            Route::Stats => Service::Stats,
            Route::Notes => Service::Notes,
            Route::Status => Service::Status,
        };
        service.name()
    }

    /// The route of service `name` in a swarm of `robots`: read from the name, once per
    /// sample that comes in, so without spelling any route's name.
    pub fn of_service(name: &str, robots: u16) -> Option<Route> {
        Service::parse(name, robots).and_then(Route::of)
    }
}

/// Why a gateway cannot take its place.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlanError {
    /// The layout has no host of that name.
    #[error("host `{0}` is not in the layout (its hosts: {1})")]
    NoSuchHost(String, String),
}

/// One host's view of the layout: what is here, what is elsewhere, and where.
#[derive(Debug, Clone)]
pub struct HostView {
    here: String,
    robots: u16,
    /// The host of the world, then of each robot by index.
    placed: Vec<String>,
}

impl HostView {
    /// The view from host `here` of `layout`, for a swarm of `robots` (the layout is checked).
    pub fn new(layout: &HostLayout, here: &str, robots: u16) -> Result<Self, PlanError> {
        if layout.get(here).is_none() {
            let all: Vec<&str> = layout.host.iter().map(|h| h.name.as_str()).collect();
            return Err(PlanError::NoSuchHost(here.to_string(), all.join(", ")));
        }
        let name =
            |h: Option<&swarm_config::HostEntry>| h.map(|h| h.name.clone()).unwrap_or_default();
        let mut placed = vec![name(layout.world_host())];
        placed.extend((1..=robots).map(|r| name(layout.host_of(r))));
        Ok(Self {
            here: here.to_string(),
            robots,
            placed,
        })
    }

    /// This host's name.
    pub fn here(&self) -> &str {
        &self.here
    }

    /// Robots of the swarm.
    pub fn robots(&self) -> u16 {
        self.robots
    }

    /// The host `id` runs on.
    pub fn host_of(&self, id: Identity) -> &str {
        let i = match id {
            Identity::World => 0,
            Identity::Robot(r) => usize::from(r.get()),
        };
        self.placed.get(i).map_or("", String::as_str)
    }

    /// Whether `id` runs on this host.
    pub fn is_local(&self, id: Identity) -> bool {
        self.runs_on(&self.here, id)
    }

    fn runs_on(&self, host: &str, id: Identity) -> bool {
        self.host_of(id) == host
    }

    /// Every identity of the swarm.
    pub fn identities(&self) -> impl Iterator<Item = Identity> + '_ {
        std::iter::once(Identity::World).chain(RobotId::all(self.robots).map(Identity::Robot))
    }

    /// The identities this host's gateway stands in for: every one that runs elsewhere.
    pub fn stands_in_for(&self) -> Vec<Identity> {
        self.identities().filter(|&i| !self.is_local(i)).collect()
    }

    /// The robots of this host.
    pub fn local_robots(&self) -> Vec<RobotId> {
        RobotId::all(self.robots)
            .filter(|&r| self.is_local(Identity::Robot(r)))
            .collect()
    }

    /// Whether a sample on `route`, published here by the holder of `claimed` (`None` for
    /// the notes, which speak for no one), is needed on another host.
    pub fn exports(&self, route: Route, claimed: Option<Identity>) -> bool {
        self.exports_from(&self.here, route, claimed)
    }

    /// [`HostView::exports`] as host `host` judges it.
    fn exports_from(&self, host: &str, route: Route, claimed: Option<Identity>) -> bool {
        let local = |i: Identity| self.runs_on(host, i);
        let world_here = local(Identity::World);
        let anyone_remote = self.placed.iter().any(|h| h != host);
        match (route, claimed) {
            (Route::Sensors(n), Some(Identity::World)) => world_here && !local(Identity::Robot(n)),
            (Route::Actuation(n), Some(Identity::Robot(m))) => {
                m == n && local(Identity::Robot(n)) && !world_here
            }
            (Route::Relay(n), Some(Identity::Robot(m))) => {
                local(Identity::Robot(m)) && !local(Identity::Robot(n))
            }
            (Route::Broadcast | Route::Heartbeat, Some(Identity::Robot(m))) => {
                local(Identity::Robot(m)) && anyone_remote
            }
            (Route::Stats, Some(Identity::Robot(m))) => local(Identity::Robot(m)) && anyone_remote,
            (Route::Notes, None) => !world_here,
            (Route::Status, Some(Identity::World)) => world_here && anyone_remote,
            _ => false,
        }
    }

    /// Whether a sample on `route` that host `from` sent, speaking for `claimed`, is taken in
    /// here: `claimed` must run on `from`, and this host must be one that needs it.
    pub fn imports(&self, from: &str, route: Route, claimed: Option<Identity>) -> bool {
        if from == self.here {
            return false;
        }
        let on_sender = claimed.is_none_or(|c| self.host_of(c) == from);
        let sent_from_there = self.exports_from(from, route, claimed);
        let needed_here = match route {
            Route::Sensors(n) | Route::Relay(n) => self.is_local(Identity::Robot(n)),
            Route::Actuation(_) | Route::Notes => self.is_local(Identity::World),
            Route::Broadcast | Route::Heartbeat | Route::Stats | Route::Status => true,
        };
        on_sender && sent_from_there && needed_here
    }

    /// The local identities to wake once a sample on `route` has been published here.
    pub fn wakes(&self, route: Route) -> Vec<Identity> {
        let local = |i: &Identity| self.is_local(*i);
        match route {
            Route::Sensors(n) | Route::Relay(n) => {
                Some(Identity::Robot(n)).into_iter().filter(local).collect()
            }
            Route::Actuation(_) => Some(Identity::World).into_iter().filter(local).collect(),
            Route::Broadcast => self
                .local_robots()
                .into_iter()
                .map(Identity::Robot)
                .collect(),
            Route::Heartbeat | Route::Stats | Route::Notes | Route::Status => Vec::new(),
        }
    }
}

/// The Zenoh key of a sample on `route` that host `from` sends: `cirba/<swarm>/<from>/<service>`.
pub fn sample_key(swarm: &str, from: &str, route: Route) -> String {
    format!("cirba/{swarm}/{from}/{}", route.service())
}

/// Every sample key of `swarm`, for a subscriber.
pub fn sample_keys(swarm: &str) -> String {
    format!("cirba/{swarm}/**")
}

/// What every sample key of `swarm` begins with, for [`parse_sample_key`]: spelled once, not
/// once per sample.
pub fn sample_prefix(swarm: &str) -> String {
    format!("cirba/{swarm}/")
}

/// The sending host and the route of sample key `key`, of the swarm whose keys begin with
/// `prefix` ([`sample_prefix`]).
pub fn parse_sample_key(prefix: &str, key: &str, robots: u16) -> Option<(String, Route)> {
    let rest = key.strip_prefix(prefix)?;
    let (host, service) = rest.split_once('/')?;
    Some((host.to_string(), Route::of_service(service, robots)?))
}

/// The liveliness key by which host `host` says `id` lives there:
/// `cirba-alive/<swarm>/<host>/<process>`.
pub fn alive_key(swarm: &str, host: &str, id: Identity) -> String {
    format!("cirba-alive/{swarm}/{host}/{}", id.process())
}

/// Every liveliness key of `swarm`, for a subscriber.
pub fn alive_keys(swarm: &str) -> String {
    format!("cirba-alive/{swarm}/**")
}

/// The host and the identity of liveliness key `key` of `swarm`.
pub fn parse_alive_key(swarm: &str, key: &str) -> Option<(String, Identity)> {
    let rest = key.strip_prefix(&format!("cirba-alive/{swarm}/"))?;
    let (host, process) = rest.split_once('/')?;
    Some((host.to_string(), Identity::of_process(process)?))
}

/// The liveliness key by which host `host`'s gateway says it is up: `cirba-gateway/<swarm>/<host>`.
pub fn gateway_key(swarm: &str, host: &str) -> String {
    format!("cirba-gateway/{swarm}/{host}")
}

/// Every gateway's liveliness key of `swarm`, for a subscriber.
pub fn gateway_keys(swarm: &str) -> String {
    format!("cirba-gateway/{swarm}/*")
}

/// The host of gateway liveliness key `key` of `swarm`.
pub fn parse_gateway_key(swarm: &str, key: &str) -> Option<String> {
    let host = key.strip_prefix(&format!("cirba-gateway/{swarm}/"))?;
    (!host.is_empty() && !host.contains('/')).then(|| host.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO: &str = "[[host]]\nname = \"a\"\naddress = \"10.77.0.1\"\nrobots = [1, 2]\nworld = true\n\n[[host]]\nname = \"b\"\naddress = \"10.77.0.2\"\nrobots = [3]\n";

    fn views() -> (HostView, HostView) {
        let layout = HostLayout::from_toml(TWO, "hosts.toml", 3).unwrap();
        (
            HostView::new(&layout, "a", 3).unwrap(),
            HostView::new(&layout, "b", 3).unwrap(),
        )
    }

    fn robot(n: u16) -> Identity {
        Identity::Robot(RobotId::new(n).unwrap())
    }

    fn id(n: u16) -> RobotId {
        RobotId::new(n).unwrap()
    }

    #[test]
    fn each_gateway_stands_in_for_what_runs_elsewhere() {
        let (a, b) = views();
        assert_eq!(a.stands_in_for(), vec![robot(3)]);
        assert_eq!(b.stands_in_for(), vec![Identity::World, robot(1), robot(2)]);
        assert_eq!(b.local_robots(), vec![id(3)]);
        let layout = HostLayout::from_toml(TWO, "hosts.toml", 3).unwrap();
        assert!(matches!(
            HostView::new(&layout, "c", 3),
            Err(PlanError::NoSuchHost(..))
        ));
    }

    #[test]
    fn only_what_a_peer_elsewhere_needs_goes_out() {
        let (a, b) = views();
        let world = Some(Identity::World);
        assert!(a.exports(Route::Sensors(id(3)), world));
        assert!(!a.exports(Route::Sensors(id(1)), world), "robot 1 is here");
        assert!(b.exports(Route::Actuation(id(3)), Some(robot(3))));
        assert!(
            !b.exports(Route::Actuation(id(3)), Some(robot(2))),
            "not its own"
        );
        assert!(a.exports(Route::Relay(id(3)), Some(robot(2))));
        assert!(
            !a.exports(Route::Relay(id(2)), Some(robot(1))),
            "a relay between locals"
        );
        assert!(b.exports(Route::Broadcast, Some(robot(3))));
        assert!(
            !b.exports(Route::Broadcast, Some(robot(1))),
            "what the gateway itself published for robot 1 does not go back"
        );
        assert!(b.exports(Route::Notes, None) && !a.exports(Route::Notes, None));
        assert!(b.exports(Route::Stats, Some(robot(3))) && a.exports(Route::Stats, Some(robot(1))));
    }

    #[test]
    fn a_sample_comes_in_only_from_the_host_of_the_identity_it_names() {
        let (a, b) = views();
        assert!(b.imports("a", Route::Sensors(id(3)), Some(Identity::World)));
        assert!(
            !b.imports("b", Route::Sensors(id(3)), Some(Identity::World)),
            "from itself"
        );
        assert!(
            !a.imports("b", Route::Heartbeat, Some(robot(1))),
            "robot 1 runs on a"
        );
        assert!(a.imports("b", Route::Heartbeat, Some(robot(3))));
        assert!(
            !a.imports("b", Route::Sensors(id(1)), Some(Identity::World)),
            "b has no world"
        );
        assert!(a.imports("b", Route::Actuation(id(3)), Some(robot(3))));
        assert!(
            !a.imports("b", Route::Actuation(id(2)), Some(robot(3))),
            "not its service"
        );
        assert!(a.imports("b", Route::Notes, None));
        assert!(!b.imports("a", Route::Notes, None), "notes go to the world");
    }

    #[test]
    fn keys_name_the_sender_and_the_service_and_read_back() {
        let key = sample_key("s1", "b", Route::Relay(id(2)));
        assert_eq!(key, "cirba/s1/b/group/relay/2");
        assert_eq!(
            parse_sample_key(&sample_prefix("s1"), &key, 3),
            Some(("b".to_string(), Route::Relay(id(2))))
        );
        assert_eq!(
            parse_sample_key(&sample_prefix("s2"), &key, 3),
            None,
            "another swarm"
        );
        assert_eq!(
            parse_sample_key(&sample_prefix("s1"), "cirba/s1/b/group/relay/9", 3),
            None
        );
        let alive = alive_key("s1", "a", Identity::World);
        assert_eq!(
            parse_alive_key("s1", &alive),
            Some(("a".to_string(), Identity::World))
        );
        assert_eq!(parse_alive_key("s1", "cirba-alive/s1/a/robot-0"), None);
        let gateway = gateway_key("s1", "b");
        assert_eq!(parse_gateway_key("s1", &gateway).as_deref(), Some("b"));
        assert_eq!(parse_gateway_key("s1", "cirba-gateway/s1/"), None);
        for route in Route::all(3) {
            assert_eq!(Route::of_service(&route.service(), 3), Some(route));
        }
        for odd in [
            "group/relay/03",
            "group/relay/+3",
            "group/relay/",
            "world/sensors/4",
            "robot/0/actuation",
            "robot/3/actuations",
        ] {
            assert_eq!(Route::of_service(odd, 3), None, "{odd}");
        }
    }

    #[test]
    fn a_sample_published_here_wakes_those_it_is_for() {
        let (a, b) = views();
        assert_eq!(b.wakes(Route::Sensors(id(3))), vec![robot(3)]);
        assert_eq!(a.wakes(Route::Actuation(id(3))), vec![Identity::World]);
        assert_eq!(a.wakes(Route::Broadcast), vec![robot(1), robot(2)]);
        assert!(a.wakes(Route::Heartbeat).is_empty());
    }
}
