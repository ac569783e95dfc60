//! What crosses a process boundary in a CIRBA swarm (ARCHITECTURE, "What crosses a process
//! boundary"): the names of the services under a swarm's namespace.
//!
//! Every process builds its service names through these functions, so that a name is spelled
//! in exactly one place.

/// Version of the wire protocol; a message of another version is refused.
pub const PROTOCOL_VERSION: u16 = 1;

/// `world/sensors/<id>`: the world's sensor frames for robot `id`.
pub fn sensors_service(robot: u16) -> String {
    format!("world/sensors/{robot}")
}

/// `robot/<id>/actuation`: robot `id`'s commands to the world.
pub fn actuation_service(robot: u16) -> String {
    format!("robot/{robot}/actuation")
}

/// `group/relay/<id>`: the relay's partial sums, from robot `id`'s predecessor.
pub fn relay_service(robot: u16) -> String {
    format!("group/relay/{robot}")
}

/// `group/broadcast`: the pivot's group gains and decisions, to every member.
pub const BROADCAST_SERVICE: &str = "group/broadcast";

/// `group/heartbeat`: every robot's liveness, light and epoch.
pub const HEARTBEAT_SERVICE: &str = "group/heartbeat";

/// `<process>/wake`: the one event service a process waits on.
pub fn wake_service(process: &str) -> String {
    format!("{process}/wake")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_architecture() {
        assert_eq!(sensors_service(2), "world/sensors/2");
        assert_eq!(actuation_service(3), "robot/3/actuation");
        assert_eq!(relay_service(1), "group/relay/1");
        assert_eq!(wake_service("robot-1"), "robot-1/wake");
    }
}
