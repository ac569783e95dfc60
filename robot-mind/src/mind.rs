//! One robot's perception-action cycle: a sensor reading and the robot's state in, an actuation
//! and the updated state out (docs/MODEL.md §1–4).
//!
//! Levels, from the top: decisions (eq. 3, 4) choose a goal; the executive turns the goal into a
//! heading reference and a speed; the PD controller (eq. 6) with the gains learned at the
//! current place turns the reference into a torque. The reflex sits below all of them: when the
//! robot is stuck it takes the motors for `escape_time` with innate gains only, consulting no
//! conceptual memory.

use formation::{LeadState, Pose2, RobotId, follower_command, slot_offset, wrap_angle};
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::control::pd_torque;
use crate::decision::{
    acts, draw_mood, learn_call, learn_light, meet_obstacle, p_respond, p_search_light, visit_place,
};
use crate::memory::{ConceptualMemory, Learned, Phyletic, Place, PlaceGains};

/// Another robot as the proximity sensor sees it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Neighbour {
    /// Which robot.
    pub robot: RobotId,
    /// Its position minus ours, x (world frame).
    pub dx: f64,
    /// Its position minus ours, y (world frame).
    pub dy: f64,
    /// Its heading.
    pub theta: f64,
}

/// The world's answer to a robot that came home after answering a call.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct HomeOutcome {
    /// The call it answered.
    pub call: u32,
    /// Whether it was fed.
    pub fed: bool,
}

/// One sensor reading, as the robot perceives it.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Sensation {
    /// Simulated time, seconds.
    pub time: f64,
    /// Odometry: the robot's own pose.
    pub pose: Pose2,
    /// Turn rate.
    pub omega: f64,
    /// Left eye's light reading.
    pub light_left: f64,
    /// Right eye's light reading.
    pub light_right: f64,
    /// Internal sense of energy.
    pub energy: f64,
    /// Contact with a wall, an obstacle or a robot.
    pub bump: bool,
    /// The open home call, if any.
    pub call: Option<u32>,
    /// The outcome of coming home, once, on the tick after arriving.
    pub outcome: Option<HomeOutcome>,
    /// Robots in proximity range.
    pub neighbours: Vec<Neighbour>,
}

impl Sensation {
    /// The light reading used for feeding, hunger and the lead: the mean of the two eyes.
    pub fn light(&self) -> f64 {
        0.5 * (self.light_left + self.light_right)
    }
}

/// What the robot commands its body to do for one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Actuation {
    /// Torque `F` on the heading (eq. 5).
    pub torque: f64,
    /// Forward speed, within `[-v_max, v_max]`.
    pub speed: f64,
    /// The call it is answering by heading home, so the world knows whom to reward.
    pub answering_call: Option<u32>,
}

/// The goal the decision level has chosen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Goal {
    /// Random walk: hold `heading` until `next_turn`, then turn by a random angle.
    Wander {
        /// Heading held.
        heading: f64,
        /// Time of the next random turn.
        next_turn: f64,
    },
    /// Goal-directed search for light: phototaxis.
    SeekLight,
    /// Return home, answering `call`.
    GoHome {
        /// The call answered.
        call: u32,
    },
}

/// The reflex's hold on the motors: reverse while turning to `heading` for the first half of
/// `escape_time`, then drive forward on it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Escape {
    /// Heading it turns to while reversing.
    pub heading: f64,
    /// When it lets go.
    pub until: f64,
}

/// What the robot was doing on a tick, for reports and recordings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum Activity {
    /// Random walk.
    Wander = 0,
    /// Phototaxis.
    SeekLight = 1,
    /// Heading home after a call.
    GoHome = 2,
    /// The reflex holds the motors.
    Escape = 3,
    /// Holding a formation slot behind the lead.
    Follow = 4,
}

impl Activity {
    /// The activity of wire code `code`, if it is one.
    pub fn from_code(code: u8) -> Option<Activity> {
        [
            Activity::Wander,
            Activity::SeekLight,
            Activity::GoHome,
            Activity::Escape,
            Activity::Follow,
        ]
        .into_iter()
        .find(|a| *a as u8 == code)
    }

    /// Its name, for people.
    pub fn name(self) -> &'static str {
        match self {
            Activity::Wander => "wander",
            Activity::SeekLight => "seek light",
            Activity::GoHome => "go home",
            Activity::Escape => "escape",
            Activity::Follow => "follow",
        }
    }
}

/// A robot's place in its formation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum GroupRole {
    /// The lead, with this many followers.
    Pivot {
        /// Followers behind it.
        followers: usize,
    },
    /// A follower holding slot `slot` (0 is the first).
    Follower {
        /// Its slot index.
        slot: usize,
    },
}

/// The group's answer to a call, as the broadcast carried it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct CallOrder {
    /// The call.
    pub call: u32,
    /// Whether the whole formation goes home.
    pub respond: bool,
}

/// What the group tells a member to act by (docs/MODEL.md §4, §6).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Directive {
    /// Pivot or follower.
    pub role: GroupRole,
    /// The group's gains (eq. 14): they drive the member's controller.
    pub gains: PlaceGains,
    /// Where the lead is, where it heads (proximity when in range, else its last report), and
    /// how fast it moves and turns (its last report).
    pub lead: LeadState,
    /// The group's latest call decision.
    pub call: Option<CallOrder>,
    /// The worst slot error a follower reported (the pivot slows down for it).
    pub worst_slot_error: f64,
}

/// Watches for "commanded to move but not moving".
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
struct StuckMonitor {
    anchor_x: f64,
    anchor_y: f64,
    since: f64,
}

impl StuckMonitor {
    fn reset(&mut self, pose: &Pose2, now: f64) {
        *self = StuckMonitor {
            anchor_x: pose.x,
            anchor_y: pose.y,
            since: now,
        };
    }

    /// Whether the robot has been stuck for `stuck_time`.
    fn stuck(&mut self, phy: &Phyletic, pose: &Pose2, now: f64, commanded: bool) -> bool {
        let r = phy.reflex();
        let moved = (pose.x - self.anchor_x).hypot(pose.y - self.anchor_y);
        if !commanded || moved > r.stuck_eps {
            self.reset(pose, now);
            return false;
        }
        now - self.since >= r.stuck_time
    }
}

/// Working memory: changes every tick and is not persisted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorkingMemory {
    /// The current goal.
    pub goal: Goal,
    /// The reflex's hold on the motors, while it lasts.
    pub escape: Option<Escape>,
    /// The place the robot is in.
    pub place: Option<Place>,
    /// Energy as last sensed.
    pub energy: f64,
    /// Hunger as last sensed.
    pub hungry: bool,
    /// Whether the last reading was above `L_h`.
    pub in_light: bool,
    /// Earliest time of the next light-search decision.
    pub next_light_decision: f64,
    /// The last home call the robot has decided on.
    pub decided_call: Option<u32>,
    /// Speed commanded on the last tick.
    pub last_speed: f64,
    stuck: StuckMonitor,
}

impl Default for WorkingMemory {
    fn default() -> Self {
        Self {
            goal: Goal::Wander {
                heading: 0.0,
                next_turn: f64::NEG_INFINITY,
            },
            escape: None,
            place: None,
            energy: 0.0,
            hungry: false,
            in_light: false,
            next_light_decision: f64::NEG_INFINITY,
            decided_call: None,
            last_speed: 0.0,
            stuck: StuckMonitor::default(),
        }
    }
}

/// Everything a robot carries from tick to tick besides its innate layer.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RobotState {
    /// Learned, persisted.
    pub conceptual: ConceptualMemory,
    /// Per tick, not persisted.
    pub working: WorkingMemory,
}

impl RobotState {
    /// A robot just born: void conceptual memory.
    pub fn newborn() -> Self {
        Self::default()
    }

    /// A robot restarted with what it had learned.
    pub fn with_memory(conceptual: ConceptualMemory) -> Self {
        Self {
            conceptual,
            working: WorkingMemory::default(),
        }
    }
}

/// What one tick decided, besides the actuation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepReport {
    /// What it was doing.
    pub activity: Activity,
    /// Whether it was hungry.
    pub hungry: bool,
    /// The place it was in.
    pub place: Place,
    /// The gains the controller used.
    pub gains: PlaceGains,
    /// `P_sl`, when a light-search decision was taken this tick.
    pub p_sl: Option<f64>,
    /// `P_rsp`, when a home-call decision was taken this tick.
    pub p_rsp: Option<f64>,
}

/// The result of one tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The command for the body.
    pub actuation: Actuation,
    /// Changes of conceptual memory made this tick, in order (already applied to the state).
    pub learned: Vec<Learned>,
    /// What was decided.
    pub report: StepReport,
}

/// The heading offset of phototaxis: toward the brighter eye, bounded.
///
/// `k_photo * (L_left - L_right) / (L_left + L_right)`, clamped to `max_heading_offset`.
pub fn phototaxis_offset(phy: &Phyletic, light_left: f64, light_right: f64) -> f64 {
    let m = phy.motion();
    let total = light_left + light_right;
    // a NaN total (no reading) steers nowhere, like darkness
    if total.is_nan() || total <= f64::EPSILON {
        return 0.0;
    }
    (m.photo_gain * (light_left - light_right) / total)
        .clamp(-m.max_heading_offset, m.max_heading_offset)
}

/// One perception-action cycle of a robot on its own.
///
/// Takes the robot's state and a sensor reading; returns the updated state and what to do.
/// Every random draw (mood, visit steps, turns) comes from `rng`.
pub fn step(
    phy: &Phyletic,
    mut state: RobotState,
    sensation: &Sensation,
    rng: &mut impl Rng,
) -> (RobotState, Step) {
    let learned = perceive(phy, &mut state, sensation, rng);
    let (actuation, report) = act(phy, &mut state, sensation, None, rng);
    (
        state,
        Step {
            actuation,
            learned,
            report,
        },
    )
}

fn learn(memory: &mut ConceptualMemory, change: Learned, learned: &mut Vec<Learned>) {
    memory.apply(&change);
    learned.push(change);
}

/// The perceptual side: places, obstacles, hunger, feeding and home outcomes. Returns what
/// was learned (already applied to the state).
pub fn perceive(
    phy: &Phyletic,
    state: &mut RobotState,
    s: &Sensation,
    rng: &mut impl Rng,
) -> Vec<Learned> {
    let mut learned = Vec::new();
    let RobotState {
        conceptual,
        working,
    } = state;
    let place = phy.place_of(s.pose.x, s.pose.y);
    if working.place != Some(place) {
        let visit = visit_place(phy, conceptual, place, rng);
        learn(conceptual, visit, &mut learned);
        working.place = Some(place);
    }
    if s.bump
        && let Some(change) = meet_obstacle(conceptual, place)
    {
        learn(conceptual, change, &mut learned);
    }

    working.energy = s.energy;
    working.hungry = s.energy < phy.senses().hunger_threshold;
    // perceptual gating: a sated robot's light stimuli do not reach the decision level
    let in_light = s.light() > phy.senses().happiness_threshold;
    if in_light && !working.in_light && working.hungry {
        let change = learn_light(conceptual);
        learn(conceptual, change, &mut learned);
    }
    working.in_light = in_light;

    if let (Some(outcome), Goal::GoHome { call }) = (s.outcome, working.goal)
        && outcome.call == call
    {
        let change = learn_call(phy, conceptual, outcome.fed);
        learn(conceptual, change, &mut learned);
        working.goal = wander_from(&s.pose, s.time);
    }
    learned
}

fn wander_from(pose: &Pose2, now: f64) -> Goal {
    Goal::Wander {
        heading: pose.theta,
        next_turn: now,
    }
}

/// The decision and executive side, with the reflex below it. `directive` is the group's word
/// for a member of a formation; `None` is a robot on its own.
pub fn act(
    phy: &Phyletic,
    state: &mut RobotState,
    s: &Sensation,
    directive: Option<&Directive>,
    rng: &mut impl Rng,
) -> (Actuation, StepReport) {
    let RobotState {
        conceptual,
        working,
    } = state;
    let place = phy.place_of(s.pose.x, s.pose.y);
    if let Some(escaping) = reflex(phy, working, s, place, rng) {
        return escaping;
    }
    let p_rsp = decide_call(phy, conceptual, working, s, directive, rng);
    let following = directive.and_then(|d| match d.role {
        GroupRole::Follower { slot } => Some((d, slot)),
        GroupRole::Pivot { .. } => None,
    });
    // a follower's light seeking is its lead's; a robot on its own or leading decides by eq. 3
    let p_sl = match following {
        None => decide_light(phy, conceptual, working, s, rng),
        Some(_) => None,
    };
    let m = phy.motion();
    let (mut theta_ref, mut speed, answering_call, activity) =
        steer(phy, working, s, following, rng);
    if let Some(d) = directive
        && let GroupRole::Pivot { followers } = d.role
        && followers > 0
        && activity != Activity::GoHome
    {
        (theta_ref, speed) = lead_gently(phy, d, s, theta_ref, speed);
    }
    let gains = match directive {
        Some(d) => d.gains,
        None => conceptual.gains_at(phy, place),
    };
    let actuation = Actuation {
        torque: pd_torque(gains, wrap_angle(theta_ref), s.pose.theta, s.omega),
        speed: speed.clamp(-m.max_speed, m.max_speed),
        answering_call,
    };
    working.last_speed = actuation.speed;
    let report = StepReport {
        activity,
        hungry: working.hungry,
        place,
        gains,
        p_sl,
        p_rsp,
    };
    (actuation, report)
}

/// The reflex: phyletic memory only, whatever the group says. Starts, continues or ends an
/// escape; while one runs, it is the robot's whole step.
fn reflex(
    phy: &Phyletic,
    working: &mut WorkingMemory,
    s: &Sensation,
    place: Place,
    rng: &mut impl Rng,
) -> Option<(Actuation, StepReport)> {
    let now = s.time;
    if working.escape.is_some_and(|e| now >= e.until) {
        working.escape = None;
        working.stuck.reset(&s.pose, now);
    }
    let commanded = working.last_speed.abs() > 1e-3;
    if working.escape.is_none() && (s.bump || working.stuck.stuck(phy, &s.pose, now, commanded)) {
        let r = phy.reflex();
        let turn = rng.random_range(-r.escape_turn..=r.escape_turn);
        working.escape = Some(Escape {
            heading: s.pose.theta + turn,
            until: now + r.escape_time,
        });
    }
    let escape = working.escape?;
    let innate = PlaceGains {
        kp: phy.gains().kp0,
        kd: phy.gains().kd0,
    };
    // reverse while turning, then drive off on the new heading: a reversal alone would
    // let the goal steer the robot straight back into what it hit
    let reversing = escape.until - now > 0.5 * phy.reflex().escape_time;
    let speed = phy.reflex().escape_speed;
    let actuation = Actuation {
        torque: pd_torque(innate, escape.heading, s.pose.theta, s.omega),
        speed: if reversing { -speed } else { speed },
        answering_call: None,
    };
    working.last_speed = actuation.speed;
    let report = StepReport {
        activity: Activity::Escape,
        hungry: working.hungry,
        place,
        gains: innate,
        p_sl: None,
        p_rsp: None,
    };
    Some((actuation, report))
}

/// Home calls: by the group's verdict (eq. 13) for a member, by eq. 4 for a robot on its own.
/// Returns the robot's own `P_rsp` when it drew one.
fn decide_call(
    phy: &Phyletic,
    conceptual: &ConceptualMemory,
    working: &mut WorkingMemory,
    s: &Sensation,
    directive: Option<&Directive>,
    rng: &mut impl Rng,
) -> Option<f64> {
    let going_home = matches!(working.goal, Goal::GoHome { .. });
    match directive {
        Some(d) => {
            if let Some(order) = d.call
                && working.decided_call != Some(order.call)
                && !going_home
            {
                working.decided_call = Some(order.call);
                if order.respond && s.call == Some(order.call) {
                    working.goal = Goal::GoHome { call: order.call };
                }
            }
            None
        }
        None => {
            let call = s.call?;
            if !working.hungry || working.decided_call == Some(call) || going_home {
                return None;
            }
            working.decided_call = Some(call);
            let p = p_respond(phy, conceptual, draw_mood(rng));
            if acts(phy, p) {
                working.goal = Goal::GoHome { call };
            }
            Some(p)
        }
    }
}

/// Light seeking by eq. 3, for a robot on its own or leading. Returns `P_sl` when it drew one.
fn decide_light(
    phy: &Phyletic,
    conceptual: &ConceptualMemory,
    working: &mut WorkingMemory,
    s: &Sensation,
    rng: &mut impl Rng,
) -> Option<f64> {
    let now = s.time;
    match working.goal {
        Goal::Wander { .. } if working.hungry && now >= working.next_light_decision => {
            working.next_light_decision = now + phy.decision().interval;
            let p = p_search_light(phy, conceptual, draw_mood(rng));
            if acts(phy, p) {
                working.goal = Goal::SeekLight;
            }
            Some(p)
        }
        Goal::SeekLight if !working.hungry => {
            working.goal = wander_from(&s.pose, now);
            None
        }
        _ => None,
    }
}

/// The executive: a heading reference, a speed, the call being answered and the activity, for
/// the robot's goal or its slot in the formation.
fn steer(
    phy: &Phyletic,
    working: &mut WorkingMemory,
    s: &Sensation,
    following: Option<(&Directive, usize)>,
    rng: &mut impl Rng,
) -> (f64, f64, Option<u32>, Activity) {
    let m = phy.motion();
    let now = s.time;
    match (&mut working.goal, following) {
        (Goal::GoHome { call }, _) => {
            let home = phy.home();
            let (dx, dy) = (home.x - s.pose.x, home.y - s.pose.y);
            let arrived = dx.hypot(dy) <= 0.5 * home.radius;
            let speed = if arrived { 0.0 } else { m.cruise_speed };
            (dy.atan2(dx), speed, Some(*call), Activity::GoHome)
        }
        (_, Some((d, slot))) => {
            let c = follower_command(
                phy.formation(),
                &d.lead,
                &s.pose,
                slot_offset(slot, phy.formation().spacing),
                m.max_speed,
            );
            (c.theta_ref, c.speed, None, Activity::Follow)
        }
        (Goal::Wander { heading, next_turn }, None) => {
            if now >= *next_turn {
                *heading = s.pose.theta + rng.random_range(-m.wander_turn..=m.wander_turn);
                *next_turn = now + m.wander_interval;
            }
            (*heading, m.cruise_speed, None, Activity::Wander)
        }
        (Goal::SeekLight, None) => (
            s.pose.theta + phototaxis_offset(phy, s.light_left, s.light_right),
            m.cruise_speed,
            None,
            Activity::SeekLight,
        ),
    }
}

/// A lead with followers turns gently and waits for the one furthest from its slot: slower,
/// never stopped, since a follower ahead of its slot waits for the slot to reach it.
fn lead_gently(
    phy: &Phyletic,
    d: &Directive,
    s: &Sensation,
    theta_ref: f64,
    speed: f64,
) -> (f64, f64) {
    let f = phy.formation();
    let error = wrap_angle(theta_ref - s.pose.theta).clamp(-f.max_lead_turn, f.max_lead_turn);
    (
        s.pose.theta + error,
        speed / (1.0 + d.worst_slot_error / f.lead_slowdown),
    )
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand::rngs::ChaCha8Rng;
    use swarm_config::SwarmConfig;

    use super::*;

    fn phy() -> Phyletic {
        Phyletic::from_config(&SwarmConfig::default())
    }

    fn sensation(time: f64) -> Sensation {
        Sensation {
            time,
            pose: Pose2 {
                x: 2.1,
                y: 2.1,
                theta: 0.3,
            },
            energy: 1.0,
            ..Sensation::default()
        }
    }

    fn rich_memory() -> ConceptualMemory {
        let phy = phy();
        let mut m = ConceptualMemory::void();
        let mut rng = ChaCha8Rng::seed_from_u64(99);
        for ix in -2..10 {
            for iy in -2..10 {
                for _ in 0..30 {
                    let l = visit_place(&phy, &m, Place { ix, iy }, &mut rng);
                    m.apply(&l);
                }
            }
        }
        m.apply(&Learned::LightExperience { p_exp_light: 40.0 });
        m.apply(&Learned::CallExperience {
            fed: true,
            p_exp_call: 25.0,
        });
        m
    }

    /// Runs `frames` through a robot with `memory`, returning the actuations and reports.
    fn run(
        memory: ConceptualMemory,
        frames: &[Sensation],
        seed: u64,
    ) -> Vec<(Actuation, Activity)> {
        let phy = phy();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut state = RobotState::with_memory(memory);
        frames
            .iter()
            .map(|f| {
                let (next, step) = super::step(&phy, state.clone(), f, &mut rng);
                state = next;
                (step.actuation, step.report.activity)
            })
            .collect()
    }

    #[test]
    fn the_escape_acts_the_same_with_an_empty_and_a_full_memory() {
        // a bump, then the reflex's whole hold on the motors
        let mut frames: Vec<Sensation> = (0..150).map(|i| sensation(i as f64 * 0.01)).collect();
        frames[0].bump = true;
        let void = run(ConceptualMemory::void(), &frames, 5);
        let full = run(rich_memory(), &frames, 5);
        assert!(void.iter().all(|(_, a)| *a == Activity::Escape));
        assert_eq!(void, full);
        assert!(void[0].0.speed < 0.0, "the escape reverses first");
        assert!(void[149].0.speed > 0.0, "then drives off");

        // the same robots away from the reflex act differently: memory matters outside it
        let calm: Vec<Sensation> = (0..5).map(|i| sensation(i as f64 * 0.01)).collect();
        let void = run(ConceptualMemory::void(), &calm, 5);
        let full = run(rich_memory(), &calm, 5);
        assert_ne!(void, full);
    }

    #[test]
    fn a_robot_commanded_to_move_that_does_not_move_escapes() {
        // the pose never changes although the robot is driving: stuck after stuck_time
        let frames: Vec<Sensation> = (0..120).map(|i| sensation(i as f64 * 0.01)).collect();
        let acts = run(ConceptualMemory::void(), &frames, 1);
        let first_escape = acts
            .iter()
            .position(|(_, a)| *a == Activity::Escape)
            .unwrap();
        let t = frames[first_escape].time;
        assert!((1.0..1.05).contains(&t), "escaped at {t}");
    }

    #[test]
    fn a_sated_robot_ignores_light_and_calls() {
        let phy = phy();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut s = sensation(0.0);
        s.light_left = 0.9;
        s.light_right = 0.9;
        s.call = Some(1);
        let (state, step) = super::step(&phy, RobotState::newborn(), &s, &mut rng);
        assert_eq!(state.conceptual.p_exp_light(), 0.0);
        assert_eq!(step.report.p_rsp, None);
        assert_eq!(step.report.p_sl, None);
        assert_eq!(step.actuation.answering_call, None);
    }

    #[test]
    fn a_hungry_robot_learns_light_once_per_feeding() {
        let phy = phy();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut state = RobotState::newborn();
        let mut lit = sensation(0.0);
        lit.energy = 0.3;
        lit.light_left = 0.8;
        lit.light_right = 0.8;
        for i in 0..10 {
            lit.time = i as f64 * 0.01;
            state = super::step(&phy, state, &lit, &mut rng).0;
        }
        assert_eq!(state.conceptual.p_exp_light(), 1.0);
        let mut dark = lit.clone();
        dark.light_left = 0.1;
        dark.light_right = 0.1;
        state = super::step(&phy, state, &dark, &mut rng).0;
        state = super::step(&phy, state, &lit, &mut rng).0;
        assert_eq!(state.conceptual.p_exp_light(), 2.0);
    }

    #[test]
    fn an_experienced_hungry_robot_answers_a_call_and_learns_from_the_outcome() {
        let phy = phy();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut memory = ConceptualMemory::void();
        memory.apply(&Learned::CallExperience {
            fed: true,
            p_exp_call: 20.0,
        });
        let mut s = sensation(0.0);
        s.energy = 0.3;
        s.call = Some(4);
        let (state, step) = super::step(&phy, RobotState::with_memory(memory), &s, &mut rng);
        assert_eq!(step.report.p_rsp, Some(1.0));
        assert_eq!(step.actuation.answering_call, Some(4));
        assert_eq!(state.working.goal, Goal::GoHome { call: 4 });
        // it heads for home's bearing: home (1,1) from (2.1,2.1) is -135 degrees
        let mut fed = s.clone();
        fed.time = 0.01;
        fed.outcome = Some(HomeOutcome {
            call: 4,
            fed: false,
        });
        let (state, step) = super::step(&phy, state, &fed, &mut rng);
        assert_eq!(state.conceptual.p_exp_call(), 17.0);
        assert!(step.learned.contains(&Learned::CallExperience {
            fed: false,
            p_exp_call: 17.0
        }));
        assert!(!matches!(state.working.goal, Goal::GoHome { .. }));
    }

    #[test]
    fn going_home_steers_to_homes_bearing() {
        let phy = phy();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut state = RobotState::newborn();
        state.working.goal = Goal::GoHome { call: 1 };
        let mut s = sensation(0.0);
        s.pose.theta = -3.0 * std::f64::consts::FRAC_PI_4;
        let (_, step) = super::step(&phy, state, &s, &mut rng);
        // already facing home: no torque, full speed
        assert!(
            step.actuation.torque.abs() < 1e-9,
            "{}",
            step.actuation.torque
        );
        assert_eq!(step.actuation.speed, 0.2);
    }

    #[test]
    fn phototaxis_turns_toward_the_brighter_eye_within_bounds() {
        let phy = phy();
        assert!(phototaxis_offset(&phy, 0.6, 0.5) > 0.0);
        assert!(phototaxis_offset(&phy, 0.5, 0.6) < 0.0);
        assert_eq!(phototaxis_offset(&phy, 1.0, 0.0), 1.0);
        assert_eq!(phototaxis_offset(&phy, 0.0, 0.0), 0.0);
        // 40 * 0.01 / 1.0 = 0.4
        assert!((phototaxis_offset(&phy, 0.505, 0.495) - 0.4).abs() < 1e-9);
    }

    #[test]
    fn entering_a_place_learns_its_gains_and_the_controller_uses_them() {
        let phy = phy();
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let (state, step) = super::step(&phy, RobotState::newborn(), &sensation(0.0), &mut rng);
        let place = phy.place_of(2.1, 2.1);
        assert_eq!(state.conceptual.visits(place), 1);
        assert_eq!(step.report.gains, state.conceptual.gains_at(&phy, place));
        assert!(step.report.gains.kp > 2.5);
        // staying in the place is not a new visit
        let (state, step) = super::step(&phy, state, &sensation(0.01), &mut rng);
        assert_eq!(state.conceptual.visits(place), 1);
        assert!(step.learned.is_empty());
    }

    #[test]
    fn the_same_seed_gives_the_same_robot() {
        let frames: Vec<Sensation> = (0..300)
            .map(|i| {
                let mut s = sensation(i as f64 * 0.01);
                s.pose.x += i as f64 * 0.002;
                s.energy = 0.5;
                s
            })
            .collect();
        assert_eq!(
            run(ConceptualMemory::void(), &frames, 11),
            run(ConceptualMemory::void(), &frames, 11)
        );
        assert_ne!(
            run(ConceptualMemory::void(), &frames, 11),
            run(ConceptualMemory::void(), &frames, 12)
        );
    }
}
