//! The true state of every body, and what each robot senses of it (docs/MODEL.md §5).
//!
//! [`World`] decides nothing for a robot: it integrates the commands it is given, feeds whoever
//! is in the light or rewarded at home, raises home calls on schedule, and reports readings.

use ipc_types::messages::MAX_NEIGHBOURS;
use nalgebra::Vector2;
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};
use swarm_config::{
    CallParams, EnergyParams, HomeBase, LightMove, PlantParams, SenseParams, SwarmConfig,
};

use crate::arena::{Arena, Contacts};
use crate::grid::Grid;
use crate::plant::{BodyState, rk4_substep};

/// What a robot commands for one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Command {
    /// Torque `F`.
    pub torque: f64,
    /// Forward speed; the world bounds it by `v_max`.
    pub speed: f64,
    /// The call the robot answers by coming home, if any.
    pub answering_call: Option<u32>,
}

/// One body and what the world tracks about it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Body {
    /// Pose and turn rate.
    pub state: BodyState,
    /// The command being applied.
    pub command: Command,
    /// Energy.
    pub energy: f64,
    /// Whether the robot's process is there (a robot not started yet, or gone, holds still).
    pub present: bool,
    /// Contact during the last tick.
    pub bump: bool,
    /// Whether the light fed it during the last tick.
    pub fed_by_light: bool,
    /// The outcome of coming home, reported on the tick after arrival.
    pub outcome: Option<(u32, bool)>,
    /// The last call this body was rewarded (or not) for.
    pub evaluated_call: u32,
}

/// Another robot within proximity range.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Proximity {
    /// Its zero-based index.
    pub index: usize,
    /// Relative position, world frame.
    pub dx: f64,
    /// Relative position, world frame.
    pub dy: f64,
    /// Its heading.
    pub theta: f64,
}

/// What one robot senses on one tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reading {
    /// Tick number.
    pub tick: u64,
    /// Simulated time, seconds.
    pub time: f64,
    /// Odometry.
    pub state: BodyState,
    /// Left eye.
    pub light_left: f64,
    /// Right eye.
    pub light_right: f64,
    /// Energy.
    pub energy: f64,
    /// Contact during the last tick.
    pub bump: bool,
    /// Whether the light fed it during the last tick.
    pub fed_by_light: bool,
    /// The open call.
    pub call: Option<u32>,
    /// The outcome of coming home, once.
    pub outcome: Option<(u32, bool)>,
    /// The robots in range, nearest first (ties by index), at most the
    /// [`MAX_NEIGHBOURS`] a sensor frame carries.
    pub neighbours: Vec<Proximity>,
}

/// Something the world did on a tick, for logs and recordings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum WorldEvent {
    /// A home call was raised.
    CallRaised {
        /// Its id (1, 2, ...).
        call: u32,
    },
    /// A light moved, as the schedule said.
    LightMoved {
        /// Index of the light.
        light: usize,
        /// New position, x.
        x: f64,
        /// New position, y.
        y: f64,
    },
    /// A robot that answered `call` came home.
    HomeReward {
        /// Zero-based robot index.
        index: usize,
        /// The call.
        call: u32,
        /// Whether it was fed.
        fed: bool,
    },
}

/// The home-call schedule: calls `1, 2, ...` at `first + (n - 1) * period`, open for `window`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CallSchedule {
    params: CallParams,
}

impl CallSchedule {
    /// The schedule of `params`.
    pub fn new(params: CallParams) -> Self {
        Self { params }
    }

    /// The number of calls raised by `time`.
    pub fn raised_by(&self, time: f64) -> u32 {
        if time < self.params.first {
            0
        } else {
            ((time - self.params.first) / self.params.period).floor() as u32 + 1
        }
    }

    /// The call open at `time`, if any.
    pub fn open_at(&self, time: f64) -> Option<u32> {
        let n = self.raised_by(time);
        if n == 0 {
            return None;
        }
        let raised = self.params.first + f64::from(n - 1) * self.params.period;
        (time < raised + self.params.window).then_some(n)
    }
}

/// The start poses of `n` robots: a grid of `start_spacing` centred on home (moved inside the
/// arena if need be), every robot facing the arena's centre.
pub fn start_states(config: &SwarmConfig, n: usize) -> Vec<BodyState> {
    let pitch = config.arena.start_spacing;
    let cols = (n as f64).sqrt().ceil().max(1.0) as usize;
    let rows = n.div_ceil(cols);
    let margin = config.plant.radius + 0.05;
    let half_w = (cols as f64 - 1.0) * pitch / 2.0;
    let half_h = (rows as f64 - 1.0) * pitch / 2.0;
    let (w, h) = (config.arena.width, config.arena.height);
    let centre_x = config
        .home
        .x
        .clamp(half_w + margin, (w - half_w - margin).max(half_w + margin));
    let centre_y = config
        .home
        .y
        .clamp(half_h + margin, (h - half_h - margin).max(half_h + margin));
    let facing = (h / 2.0 - centre_y).atan2(w / 2.0 - centre_x);
    (0..n)
        .map(|i| BodyState {
            x: centre_x - half_w + (i % cols) as f64 * pitch,
            y: centre_y - half_h + (i / cols) as f64 * pitch,
            theta: facing,
            omega: 0.0,
        })
        .collect()
}

/// The simulated world.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    arena: Arena,
    plant: PlantParams,
    senses: SenseParams,
    energy: EnergyParams,
    home: HomeBase,
    calls: CallSchedule,
    max_speed: f64,
    control_hz: f64,
    substeps: u32,
    tick: u64,
    bodies: Vec<Body>,
    light_moves: Vec<LightMove>,
    /// The bodies by where they are, for sensing: rebuilt whenever they move.
    sensing: Grid,
    /// The space each tick works in, kept so that a tick allocates nothing.
    scratch: TickScratch,
}

/// What a tick's physics works in, kept from tick to tick.
#[derive(Debug, Clone, Default, PartialEq)]
struct TickScratch {
    contacts: Contacts,
    positions: Vec<Vector2<f64>>,
    points: Vec<(f64, f64)>,
    movable: Vec<bool>,
    bumped: Vec<bool>,
}

impl World {
    /// The world of `config` at tick 0, with every robot at its start pose and not yet present.
    pub fn new(config: &SwarmConfig) -> Self {
        let n = usize::from(config.swarm.robots);
        let bodies = start_states(config, n)
            .into_iter()
            .map(|state| Body {
                state,
                command: Command::default(),
                energy: config.energy.initial,
                present: false,
                bump: false,
                fed_by_light: false,
                outcome: None,
                evaluated_call: 0,
            })
            .collect();
        let mut world = Self {
            arena: Arena::from_config(config),
            plant: config.plant,
            senses: config.senses,
            energy: config.energy,
            home: config.home,
            calls: CallSchedule::new(config.calls),
            max_speed: config.motion.max_speed,
            control_hz: config.swarm.control_hz,
            substeps: config.substeps(),
            tick: 0,
            bodies,
            light_moves: {
                let mut moves = config.light_moves.clone();
                moves.sort_by(|a, b| a.at.total_cmp(&b.at));
                moves
            },
            sensing: Grid::default(),
            scratch: TickScratch::default(),
        };
        world.reindex();
        world
    }

    /// Sorts the bodies into the sensing grid again, after they moved.
    fn reindex(&mut self) {
        let points = &mut self.scratch.points;
        points.clear();
        points.extend(self.bodies.iter().map(|b| (b.state.x, b.state.y)));
        self.sensing.rebuild(points, self.senses.sense_range);
    }

    /// The current tick.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Simulated time of the current tick, seconds.
    pub fn time(&self) -> f64 {
        self.tick as f64 / self.control_hz
    }

    /// The arena.
    pub fn arena(&self) -> &Arena {
        &self.arena
    }

    /// Every body, by zero-based robot index.
    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }

    /// Marks robot `index` as present (its process runs) or gone; a gone robot holds still.
    pub fn set_present(&mut self, index: usize, present: bool) {
        if let Some(b) = self.bodies.get_mut(index) {
            b.present = present;
            if !present {
                b.command = Command::default();
                b.state.omega = 0.0;
            }
        }
    }

    /// Sets the command robot `index` applies from now on; ignored for a robot not present.
    pub fn command(&mut self, index: usize, command: Command) {
        if let Some(b) = self.bodies.get_mut(index)
            && b.present
        {
            b.command = command;
        }
    }

    /// The light each eye of a body sees, without noise.
    pub fn eye_lights(&self, state: &BodyState) -> (f64, f64) {
        let s = &self.senses;
        let at = |angle: f64| {
            let a = state.theta + angle;
            Vector2::new(
                state.x + s.eye_offset * a.cos(),
                state.y + s.eye_offset * a.sin(),
            )
        };
        let eye = s.eye_angle_deg.to_radians();
        (self.arena.light_at(at(eye)), self.arena.light_at(at(-eye)))
    }

    /// What robot `index` senses now. Noise, when configured, is drawn from `rng`.
    pub fn sense(&self, index: usize, rng: &mut impl Rng) -> Option<Reading> {
        let body = self.bodies.get(index)?;
        let (mut left, mut right) = self.eye_lights(&body.state);
        if self.senses.light_noise_std > 0.0 {
            let (n1, n2) = gaussian_pair(rng);
            left = (left + self.senses.light_noise_std * n1).max(0.0);
            right = (right + self.senses.light_noise_std * n2).max(0.0);
        }
        let (x, y) = (body.state.x, body.state.y);
        let range = self.senses.sense_range;
        // squared distances order the robots as distances do, without a square root each
        let reach = range * range;
        let squared = |p: &Proximity| p.dx * p.dx + p.dy * p.dy;
        let mut neighbours: Vec<Proximity> = self
            .sensing
            .near(x, y)
            .filter(|&j| j != index)
            .map(|j| {
                let other = &self.bodies[j].state;
                Proximity {
                    index: j,
                    dx: other.x - x,
                    dy: other.y - y,
                    theta: other.theta,
                }
            })
            .filter(|p| squared(p) <= reach)
            .collect();
        let nearer = |a: &Proximity, b: &Proximity| {
            squared(a)
                .total_cmp(&squared(b))
                .then(a.index.cmp(&b.index))
        };
        // in a crowd only the nearest count: pick them, then sort them alone
        if neighbours.len() > MAX_NEIGHBOURS {
            neighbours.select_nth_unstable_by(MAX_NEIGHBOURS - 1, nearer);
            neighbours.truncate(MAX_NEIGHBOURS);
        }
        neighbours.sort_unstable_by(nearer);
        Some(Reading {
            tick: self.tick,
            time: self.time(),
            state: body.state,
            light_left: left,
            light_right: right,
            energy: body.energy,
            bump: body.bump,
            fed_by_light: body.fed_by_light,
            call: self.calls.open_at(self.time()),
            outcome: body.outcome,
            neighbours,
        })
    }

    /// Advances one control tick: physics in RK4 substeps with contacts, then energy, feeding,
    /// home rewards (drawn from `rng`) and the call schedule.
    pub fn advance(&mut self, rng: &mut impl Rng) -> Vec<WorldEvent> {
        self.integrate();
        self.feed_by_light();
        self.tick += 1;
        let mut events = Vec::new();
        let raised = self.raise_calls_and_move_lights(&mut events);
        self.reward_at_home(raised, rng, &mut events);
        events
    }

    /// The tick's physics: RK4 substeps of every present body, each followed by contacts.
    /// Leaves, per body, whether it touched a wall, an obstacle or another body.
    fn integrate(&mut self) {
        let dt = 1.0 / self.control_hz / f64::from(self.substeps);
        let radius = self.plant.radius;
        let TickScratch {
            contacts,
            positions,
            movable,
            bumped,
            ..
        } = &mut self.scratch;
        movable.clear();
        movable.extend(self.bodies.iter().map(|b| b.present));
        bumped.clear();
        bumped.resize(self.bodies.len(), false);
        for _ in 0..self.substeps {
            for b in self.bodies.iter_mut().filter(|b| b.present) {
                let speed = b.command.speed.clamp(-self.max_speed, self.max_speed);
                b.state = rk4_substep(&self.plant, b.state, b.command.torque, speed, dt);
            }
            positions.clear();
            positions.extend(
                self.bodies
                    .iter()
                    .map(|b| Vector2::new(b.state.x, b.state.y)),
            );
            let touched = contacts.separate(positions, movable, radius);
            for (i, (b, p)) in self.bodies.iter_mut().zip(positions.iter_mut()).enumerate() {
                if !b.present {
                    continue;
                }
                let walls = self.arena.push_out(p, radius);
                bumped[i] |= walls || touched[i];
                b.state.x = p.x;
                b.state.y = p.y;
            }
        }
        self.reindex();
    }

    /// Bump sensors, and energy: decay, and feeding while the light exceeds `L_h`.
    fn feed_by_light(&mut self) {
        let tick_dt = 1.0 / self.control_hz;
        let threshold = self.senses.happiness_threshold;
        for i in 0..self.bodies.len() {
            let (l, r) = self.eye_lights(&self.bodies[i].state);
            let light = 0.5 * (l + r);
            let b = &mut self.bodies[i];
            b.bump = self.scratch.bumped[i];
            b.outcome = None;
            if !b.present {
                b.fed_by_light = false;
                continue;
            }
            b.fed_by_light = light > threshold;
            let gain = if b.fed_by_light {
                self.energy.feed_rate
            } else {
                0.0
            };
            b.energy =
                (b.energy + (gain - self.energy.decay) * tick_dt).clamp(0.0, self.energy.max);
        }
    }

    /// The schedules at the new time: a call raised this tick, lights moved. Returns the
    /// latest call raised so far.
    fn raise_calls_and_move_lights(&mut self, events: &mut Vec<WorldEvent>) -> u32 {
        let tick_dt = 1.0 / self.control_hz;
        let now = self.time();
        let raised_before = self.calls.raised_by(now - tick_dt);
        let raised = self.calls.raised_by(now);
        if raised > raised_before {
            events.push(WorldEvent::CallRaised { call: raised });
        }
        while self.light_moves.first().is_some_and(|m| m.at <= now + 1e-9) {
            let m = self.light_moves.remove(0);
            if let Some(l) = self.arena.lights.get_mut(m.light) {
                l.x = m.x;
                l.y = m.y;
                events.push(WorldEvent::LightMoved {
                    light: m.light,
                    x: m.x,
                    y: m.y,
                });
            }
        }
        raised
    }

    /// Rewards, drawn from `rng`, for the robots come home for a call raised by now.
    fn reward_at_home(&mut self, raised: u32, rng: &mut impl Rng, events: &mut Vec<WorldEvent>) {
        let (home, p_reward, meal, max) = (
            Vector2::new(self.home.x, self.home.y),
            self.calls_reward_probability(),
            self.energy.home_meal,
            self.energy.max,
        );
        for (index, b) in self.bodies.iter_mut().enumerate() {
            let Some(call) = b.command.answering_call else {
                continue;
            };
            let at_home = (Vector2::new(b.state.x, b.state.y) - home).norm() <= self.home.radius;
            if b.present && at_home && call <= raised && call > b.evaluated_call {
                let fed = rng.random_bool(p_reward);
                b.evaluated_call = call;
                b.outcome = Some((call, fed));
                if fed {
                    b.energy = (b.energy + meal).min(max);
                }
                events.push(WorldEvent::HomeReward { index, call, fed });
            }
        }
    }

    fn calls_reward_probability(&self) -> f64 {
        self.calls.params.reward_probability
    }
}

/// Two independent standard normal draws (Box-Muller).
fn gaussian_pair(rng: &mut impl Rng) -> (f64, f64) {
    // 1 - U lies in (0, 1], so the logarithm is finite
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    let r = (-2.0 * u1.ln()).sqrt();
    let a = std::f64::consts::TAU * u2;
    (r * a.cos(), r * a.sin())
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand::rngs::ChaCha8Rng;

    use super::*;

    fn config(text: &str) -> SwarmConfig {
        SwarmConfig::from_toml(text, "test").unwrap()
    }

    fn present_world(text: &str) -> World {
        let mut w = World::new(&config(text));
        for i in 0..w.bodies().len() {
            w.set_present(i, true);
        }
        w
    }

    #[test]
    fn robots_start_around_home_apart_and_inside() {
        let c = SwarmConfig::default();
        for n in [1usize, 3, 16, 64] {
            let s = start_states(&c, n);
            assert_eq!(s.len(), n);
            for (i, a) in s.iter().enumerate() {
                assert!(a.x > c.plant.radius && a.x < c.arena.width - c.plant.radius);
                assert!(a.y > c.plant.radius && a.y < c.arena.height - c.plant.radius);
                for b in &s[i + 1..] {
                    assert!((a.x - b.x).hypot(a.y - b.y) >= 2.0 * c.plant.radius);
                }
            }
        }
        let three = start_states(&c, 3);
        for s in &three {
            assert!((s.x - 1.0).hypot(s.y - 1.0) <= c.home.radius);
        }
    }

    #[test]
    fn the_call_schedule_by_hand() {
        let s = CallSchedule::new(SwarmConfig::default().calls);
        assert_eq!(s.raised_by(29.99), 0);
        assert_eq!(s.open_at(29.99), None);
        assert_eq!(s.open_at(30.0), Some(1));
        assert_eq!(s.open_at(54.99), Some(1));
        assert_eq!(s.open_at(55.0), None);
        assert_eq!(s.open_at(60.0), Some(2));
        assert_eq!(s.raised_by(95.0), 3);
    }

    #[test]
    fn a_robot_not_present_holds_still() {
        let mut w = World::new(&SwarmConfig::default());
        let before = w.bodies()[0].state;
        w.command(
            0,
            Command {
                torque: 1.0,
                speed: 0.2,
                answering_call: None,
            },
        );
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for _ in 0..100 {
            w.advance(&mut rng);
        }
        assert_eq!(w.bodies()[0].state, before);
        assert_eq!(w.tick(), 100);
    }

    #[test]
    fn commanded_bodies_move_and_speed_is_bounded() {
        let mut w = present_world("");
        let start = w.bodies()[0].state;
        w.command(
            0,
            Command {
                torque: 0.1 * start.theta,
                speed: 5.0,
                answering_call: None,
            },
        );
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for _ in 0..100 {
            w.advance(&mut rng);
        }
        let end = w.bodies()[0].state;
        let moved = (end.x - start.x).hypot(end.y - start.y);
        assert!(
            (moved - 0.3).abs() < 1e-6,
            "1 s at v_max = 0.3 m/s moved {moved}"
        );
    }

    #[test]
    fn energy_decays_and_light_feeds() {
        // one robot parked at the light, one far from it
        let mut w = present_world("[swarm]\nrobots = 2\n[energy]\ninitial = 0.5\n");
        w.bodies[0].state.x = 8.0;
        w.bodies[0].state.y = 7.0;
        w.reindex();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for _ in 0..100 {
            w.advance(&mut rng);
        }
        assert!((w.bodies()[0].energy - (0.5 + 0.09)).abs() < 1e-9);
        assert!((w.bodies()[1].energy - (0.5 - 0.01)).abs() < 1e-9);
        assert!(w.bodies()[0].fed_by_light && !w.bodies()[1].fed_by_light);
    }

    #[test]
    fn eyes_see_more_on_the_side_of_the_light() {
        let w = World::new(&SwarmConfig::default());
        // facing +x with the light up and to the left
        let s = BodyState {
            x: 6.0,
            y: 5.0,
            theta: 0.0,
            omega: 0.0,
        };
        let (l, r) = w.eye_lights(&s);
        assert!(l > r);
    }

    #[test]
    fn answering_robots_are_rewarded_once_at_home_per_call() {
        let mut w = present_world(
            "[swarm]\nrobots = 1\n[energy]\ninitial = 0.5\n[calls]\nfirst = 0.0\nreward_probability = 1.0\n",
        );
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        w.advance(&mut rng);
        w.command(
            0,
            Command {
                torque: 0.0,
                speed: 0.0,
                answering_call: Some(1),
            },
        );
        let energy = w.bodies()[0].energy;
        let events = w.advance(&mut rng);
        assert!(events.contains(&WorldEvent::HomeReward {
            index: 0,
            call: 1,
            fed: true
        }));
        let r = w.sense(0, &mut rng).unwrap();
        assert_eq!(r.outcome, Some((1, true)));
        assert!(r.energy > energy + 0.29);
        // the outcome is reported once, and no second reward for the same call
        let events = w.advance(&mut rng);
        assert!(events.is_empty());
        assert_eq!(w.sense(0, &mut rng).unwrap().outcome, None);
    }

    #[test]
    fn a_robot_not_answering_is_not_rewarded() {
        let mut w =
            present_world("[swarm]\nrobots = 1\n[calls]\nfirst = 0.0\nreward_probability = 1.0\n");
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for _ in 0..10 {
            assert!(
                w.advance(&mut rng)
                    .iter()
                    .all(|e| !matches!(e, WorldEvent::HomeReward { .. }))
            );
        }
    }

    #[test]
    fn robots_sense_their_neighbours_in_range_nearest_first() {
        let mut w = present_world("[swarm]\nrobots = 4\n");
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        w.bodies[3].state.x = 9.0;
        w.bodies[3].state.y = 9.0;
        w.reindex();
        let r = w.sense(0, &mut rng).unwrap();
        let ids: Vec<usize> = r.neighbours.iter().map(|n| n.index).collect();
        assert_eq!(ids.len(), 2, "robot 4 is out of range: {ids:?}");
        assert!(ids.contains(&1) && ids.contains(&2));
        let d: Vec<f64> = r.neighbours.iter().map(|n| n.dx.hypot(n.dy)).collect();
        assert!(d[0] <= d[1]);
        let n = r.neighbours[0];
        let other = w.bodies()[n.index].state;
        assert_eq!(n.theta, other.theta);
        assert!((r.state.x + n.dx - other.x).abs() < 1e-12);
    }

    #[test]
    fn in_a_crowd_a_robot_senses_the_nearest_a_frame_carries_as_a_look_at_everyone_finds() {
        let mut w = present_world("[swarm]\nrobots = 64\n");
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for b in &mut w.bodies {
            b.state.x = rng.random_range(2.0..6.0);
            b.state.y = rng.random_range(2.0..6.0);
        }
        w.reindex();
        for i in 0..w.bodies.len() {
            let me = w.bodies[i].state;
            let mut everyone: Vec<(f64, usize)> = (0..w.bodies.len())
                .filter(|&j| j != i)
                .map(|j| {
                    let o = w.bodies[j].state;
                    ((o.x - me.x).powi(2) + (o.y - me.y).powi(2), j)
                })
                .filter(|&(d, _)| d <= w.senses.sense_range.powi(2))
                .collect();
            everyone.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            everyone.truncate(MAX_NEIGHBOURS);
            let sensed: Vec<usize> = w
                .sense(i, &mut rng)
                .unwrap()
                .neighbours
                .iter()
                .map(|n| n.index)
                .collect();
            let expected: Vec<usize> = everyone.iter().map(|&(_, j)| j).collect();
            assert_eq!(sensed, expected, "robot {i}");
        }
    }

    #[test]
    fn colliding_robots_bump() {
        let mut w = present_world("[swarm]\nrobots = 2\n");
        w.bodies[1].state.x = w.bodies[0].state.x + 0.15;
        w.bodies[1].state.y = w.bodies[0].state.y;
        w.reindex();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        w.advance(&mut rng);
        assert!(w.bodies()[0].bump && w.bodies()[1].bump);
        let (a, b) = (w.bodies()[0].state, w.bodies()[1].state);
        assert!((a.x - b.x).hypot(a.y - b.y) >= 0.2 - 1e-9);
    }

    #[test]
    fn lights_move_on_schedule() {
        let mut w = present_world("light_moves = [{ at = 0.05, light = 0, x = 2.0, y = 3.0 }]\n");
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for _ in 0..4 {
            assert!(w.advance(&mut rng).is_empty());
        }
        let events = w.advance(&mut rng);
        assert_eq!(
            events,
            vec![WorldEvent::LightMoved {
                light: 0,
                x: 2.0,
                y: 3.0
            }]
        );
        assert_eq!((w.arena().lights[0].x, w.arena().lights[0].y), (2.0, 3.0));
    }

    #[test]
    fn noise_is_drawn_only_when_asked_for_and_is_reproducible() {
        let w = World::new(&config("[senses]\nlight_noise_std = 0.05\n"));
        let a = w.sense(0, &mut ChaCha8Rng::seed_from_u64(4)).unwrap();
        let b = w.sense(0, &mut ChaCha8Rng::seed_from_u64(4)).unwrap();
        assert_eq!(a, b);
        let (l, _) = w.eye_lights(&w.bodies()[0].state);
        assert_ne!(a.light_left, l);
        let quiet = World::new(&SwarmConfig::default());
        let q = quiet.sense(0, &mut ChaCha8Rng::seed_from_u64(4)).unwrap();
        assert_eq!(q.light_left, quiet.eye_lights(&quiet.bodies()[0].state).0);
    }
}
