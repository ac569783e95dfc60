//! Forged messages: what a stray tool, a buggy client or an impostor might publish on a
//! swarm's services. Garbage fills every field at random; a mutation takes a genuine message
//! and changes what the findings against the swarm changed: a newer epoch naming the pivot or
//! a follower, a round of `u64::MAX`, gains of `1e300`, another sender, a new incarnation.

use ipc_types::messages::{
    ActuationFrame, GroupBroadcast, Heartbeat, MAX_ROBOTS, RelayFrame, SensorFrame,
};
use rand::RngExt;
use rand::rngs::ChaCha8Rng;

use super::schedule::{Channel, Forgery};

/// A message on its way.
#[derive(Debug, Clone, PartialEq)]
pub enum Msg {
    /// A sensor frame, to a robot.
    Frame(Box<SensorFrame>),
    /// A relay, to a robot.
    Relay(Box<RelayFrame>),
    /// A broadcast, to every robot.
    Broadcast(Box<GroupBroadcast>),
    /// A heartbeat, to every robot and the world.
    Heartbeat(Box<Heartbeat>),
    /// An answer, to the world.
    Actuation(Box<ActuationFrame>),
}

/// The latest genuine message of each kind, for forgeries to start from.
#[derive(Debug, Clone, Default)]
pub struct Genuine {
    /// The latest broadcast.
    pub broadcast: Option<GroupBroadcast>,
    /// The latest relay.
    pub relay: Option<RelayFrame>,
    /// The latest heartbeat.
    pub heartbeat: Option<Heartbeat>,
    /// The latest sensor frame.
    pub frame: Option<SensorFrame>,
    /// The latest answer.
    pub actuation: Option<ActuationFrame>,
}

/// A value a careless or hostile writer might put in a floating-point field.
fn absurd(rng: &mut ChaCha8Rng) -> f64 {
    match rng.random_range(0..6) {
        0 => 1e300,
        1 => -1e6,
        2 => f64::NAN,
        3 => f64::INFINITY,
        4 => 9.5,
        _ => rng.random_range(-100.0..100.0),
    }
}

fn any_robot(rng: &mut ChaCha8Rng, robots: u16) -> u16 {
    match rng.random_range(0..8) {
        0 => 0,
        1 => 99,
        _ => rng.random_range(1..=robots),
    }
}

fn newer_epoch(rng: &mut ChaCha8Rng, wire: u64, robots: u16) -> u64 {
    let number = (wire >> 16) + rng.random_range(1..=5);
    let pivot = match rng.random_range(0..4) {
        0 => u64::from(rng.random_range(1..=robots)),
        _ => wire & 0xffff,
    };
    match rng.random_range(0..10) {
        0 => u64::MAX,
        1 => (u64::from(u32::MAX) << 16) | pivot,
        _ => (number << 16) | pivot,
    }
}

fn mutate_broadcast(rng: &mut ChaCha8Rng, b: &mut GroupBroadcast, robots: u16) {
    for _ in 0..rng.random_range(1..=3) {
        match rng.random_range(0..9) {
            0 => {
                b.kind = 1;
                b.next_epoch = newer_epoch(rng, b.epoch, robots);
                b.lead = (b.next_epoch & 0xffff) as u16;
            }
            1 => {
                b.round = [u64::MAX, b.round.wrapping_add(rng.random_range(2..1000)), 0]
                    [rng.random_range(0..3)]
            }
            2 => b.kp_g = absurd(rng),
            3 => b.kd_g = absurd(rng),
            4 => b.pivot = any_robot(rng, robots),
            5 => {
                b.roster_len = rng.random_range(0..=robots);
                for slot in b.roster.iter_mut().take(usize::from(b.roster_len)) {
                    *slot = any_robot(rng, robots);
                }
            }
            6 => b.decision = rng.random(),
            7 => b.epoch = newer_epoch(rng, b.epoch, robots),
            _ => b.count = rng.random_range(0..=MAX_ROBOTS + 3),
        }
    }
}

fn mutate_relay(rng: &mut ChaCha8Rng, r: &mut RelayFrame, robots: u16) {
    for _ in 0..rng.random_range(1..=3) {
        match rng.random_range(0..6) {
            0 => r.from = any_robot(rng, robots),
            1 => r.epoch = newer_epoch(rng, r.epoch, robots),
            2 => {
                r.round = [u64::MAX, r.round.wrapping_add(rng.random_range(1..1000))]
                    [rng.random_range(0..2)]
            }
            3 => r.contributions[0].kp = absurd(rng),
            4 => r.contributions[0].robot_id = any_robot(rng, robots),
            _ => r.count = rng.random_range(0..=MAX_ROBOTS + 3),
        }
    }
}

fn mutate_heartbeat(rng: &mut ChaCha8Rng, h: &mut Heartbeat, robots: u16) {
    for _ in 0..rng.random_range(1..=3) {
        match rng.random_range(0..6) {
            0 => h.robot_id = any_robot(rng, robots),
            1 => h.incarnation = rng.random(),
            2 => h.status = rng.random_range(0..4),
            3 => h.epoch = newer_epoch(rng, h.epoch, robots),
            4 => h.sent_ns = [0, u64::MAX][rng.random_range(0..2)],
            _ => h.light = absurd(rng),
        }
    }
}

fn garbage_broadcast(rng: &mut ChaCha8Rng) -> GroupBroadcast {
    let mut b = GroupBroadcast {
        protocol: if rng.random_bool(0.8) {
            ipc_types::PROTOCOL_VERSION
        } else {
            rng.random()
        },
        pivot: rng.random_range(0..8),
        lead: rng.random_range(0..8),
        roster_len: rng.random_range(0..70),
        count: rng.random_range(0..70),
        succession_len: rng.random_range(0..70),
        kind: rng.random_range(0..3),
        decision: rng.random_range(0..4),
        call: rng.random(),
        decided_call: rng.random(),
        epoch: rng.random(),
        next_epoch: rng.random(),
        round: rng.random(),
        tick: rng.random(),
        kp_g: absurd(rng),
        kd_g: absurd(rng),
        p_rsp: absurd(rng),
        ..GroupBroadcast::default()
    };
    for slot in b.roster.iter_mut().chain(b.succession.iter_mut()).take(16) {
        *slot = rng.random_range(0..8);
    }
    b
}

fn garbage_relay(rng: &mut ChaCha8Rng) -> RelayFrame {
    let mut r = RelayFrame {
        from: rng.random_range(0..8),
        to: rng.random_range(0..8),
        count: rng.random_range(0..70),
        epoch: rng.random(),
        round: rng.random(),
        tick: rng.random(),
        ..RelayFrame::default()
    };
    for c in r.contributions.iter_mut().take(4) {
        c.robot_id = rng.random_range(0..8);
        c.kp = absurd(rng);
        c.kd = absurd(rng);
        c.mood = absurd(rng);
        c.hungry = rng.random();
    }
    r
}

fn garbage_heartbeat(rng: &mut ChaCha8Rng) -> Heartbeat {
    Heartbeat {
        protocol: ipc_types::PROTOCOL_VERSION,
        robot_id: rng.random_range(0..8),
        status: rng.random_range(0..4),
        pid: rng.random(),
        seq: rng.random(),
        incarnation: rng.random(),
        epoch: rng.random(),
        tick: rng.random(),
        light: absurd(rng),
        sent_ns: rng.random(),
        ..Heartbeat::default()
    }
}

fn garbage_frame(rng: &mut ChaCha8Rng, robot: u16) -> SensorFrame {
    SensorFrame {
        protocol: ipc_types::PROTOCOL_VERSION,
        robot_id: robot,
        neighbour_count: rng.random(),
        bump: rng.random(),
        call: rng.random(),
        tick: rng.random(),
        sim_time: absurd(rng),
        x: absurd(rng),
        y: absurd(rng),
        theta: absurd(rng),
        light_left: absurd(rng),
        light_right: absurd(rng),
        energy: absurd(rng),
        ..SensorFrame::default()
    }
}

fn garbage_actuation(rng: &mut ChaCha8Rng, robot: u16) -> ActuationFrame {
    ActuationFrame {
        protocol: ipc_types::PROTOCOL_VERSION,
        robot_id: robot,
        tick: rng.random_range(0..100_000),
        torque: absurd(rng),
        speed: absurd(rng),
        role: rng.random(),
        ..ActuationFrame::default()
    }
}

/// What a forgery starts from: the genuine message when it mutates one it has, else garbage.
fn base<T: Copy>(genuine: Option<&T>, mutated: bool, garbage: impl FnOnce() -> T) -> T {
    match (genuine, mutated) {
        (Some(g), true) => *g,
        _ => garbage(),
    }
}

/// A forged message of `forgery` on `channel`, about robot `robot` of a swarm of `robots`.
/// `claim`: the identity the message names as its sender, when it must name one (an
/// impostor's); else the forgery picks.
pub fn forge(
    rng: &mut ChaCha8Rng,
    forgery: Forgery,
    channel: Channel,
    robot: u16,
    robots: u16,
    genuine: &Genuine,
    claim: Option<u16>,
) -> Msg {
    let mutated = forgery == Forgery::Mutated;
    match channel {
        Channel::Broadcast => {
            let mut b = base(genuine.broadcast.as_ref(), mutated, || {
                garbage_broadcast(rng)
            });
            if mutated {
                mutate_broadcast(rng, &mut b, robots);
            }
            if let Some(c) = claim {
                b.pivot = c;
            }
            Msg::Broadcast(Box::new(b))
        }
        Channel::Relay => {
            let mut r = base(genuine.relay.as_ref(), mutated, || garbage_relay(rng));
            if mutated {
                mutate_relay(rng, &mut r, robots);
            }
            if let Some(c) = claim {
                r.from = c;
            }
            r.to = if r.to == 0 || r.to > robots {
                robot
            } else {
                r.to
            };
            Msg::Relay(Box::new(r))
        }
        Channel::Heartbeat => {
            let mut h = base(genuine.heartbeat.as_ref(), mutated, || {
                garbage_heartbeat(rng)
            });
            if mutated {
                mutate_heartbeat(rng, &mut h, robots);
            }
            if let Some(c) = claim {
                h.robot_id = c;
            }
            Msg::Heartbeat(Box::new(h))
        }
        Channel::Frame => {
            let mut f = base(genuine.frame.as_ref(), mutated, || {
                garbage_frame(rng, robot)
            });
            if mutated {
                f.tick = f.tick.wrapping_add(rng.random_range(0..1000));
                f.x = absurd(rng);
            }
            f.robot_id = robot;
            Msg::Frame(Box::new(f))
        }
        Channel::Actuation => {
            let mut a = base(genuine.actuation.as_ref(), mutated, || {
                garbage_actuation(rng, robot)
            });
            if mutated {
                a.torque = absurd(rng);
            }
            a.robot_id = claim.unwrap_or(robot);
            Msg::Actuation(Box::new(a))
        }
    }
}
