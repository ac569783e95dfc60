//! The data of the paper's Figures 2, 3 and 4, drawn from the model with a seed (docs/MODEL.md §7).
//!
//! Every number comes from the same pure functions the robots run: eq. 3 and 4 and the learning
//! rules of `robot-proc`, eq. 9 of `robot-proc`, eq. 14 of `formation`'s relay fold, and eq. 8a
//! of `world-proc`'s plant.

use formation::{Contribution, FoldError, RelayFold, RobotId};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use robot_mind::decision::{
    acts, draw_mood, learn_call, learn_light, p_respond, p_search_light, visit_place,
};
use robot_mind::{ConceptualMemory, Phyletic, Place, PlaceGains};
use serde::Serialize;
use swarm_config::{SwarmConfig, derive_seed};
use world_engine::{StepSpec, heading_response, overshoot, settling_time, steady_heading};

/// Seed stream of Fig. 2's robot.
const FIG2_STREAM: u64 = 2;
/// Seed streams of Fig. 3's robots start after this.
const FIG3_STREAM_BASE: u64 = 300;

/// A contribution that carries only gains: what eq. 14 averages.
fn gains_only(robot: RobotId, g: PlaceGains) -> Contribution {
    Contribution {
        robot,
        kp: g.kp,
        kd: g.kd,
        mood: 0.5,
        p_exp_call_dl: 0.0,
        light: 0.0,
        hungry: false,
        slot_error: 0.0,
        stamp_ns: 0,
    }
}

/// One trial of Fig. 2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ProbabilityTrial {
    /// Trial number, from 1.
    pub trial: u32,
    /// `P_sl` of the trial's light-search decision (eq. 3).
    pub p_sl: f64,
    /// `P_rsp` of the trial's home-call decision (eq. 4).
    pub p_rsp: f64,
}

/// Fig. 2: one robot's decisions over `figures.trials` trials, learning from a void memory.
///
/// A trial is one light-search decision and one home call. Searching finds light with
/// `p_find_seeking`, a random walk with `p_find_wandering`; being fed raises `P_exp_light`.
/// Answering the call is rewarded with `p_home_reward`, and raises or lowers `P_exp_call`.
pub fn probability_trials(config: &SwarmConfig, seed: u64) -> Vec<ProbabilityTrial> {
    let phy = Phyletic::from_config(config);
    let f = &config.figures;
    let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(seed, FIG2_STREAM));
    let mut memory = ConceptualMemory::void();
    (1..=f.trials)
        .map(|trial| {
            let p_sl = p_search_light(&phy, &memory, draw_mood(&mut rng));
            let p_find = if acts(&phy, p_sl) {
                f.p_find_seeking
            } else {
                f.p_find_wandering
            };
            if rng.random_bool(p_find) {
                memory.apply(&learn_light(&memory));
            }
            let p_rsp = p_respond(&phy, &memory, draw_mood(&mut rng));
            if acts(&phy, p_rsp) {
                let fed = rng.random_bool(config.calls.reward_probability);
                memory.apply(&learn_call(&phy, &memory, fed));
            }
            ProbabilityTrial { trial, p_sl, p_rsp }
        })
        .collect()
}

/// One point of Fig. 3.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GainPoint {
    /// Visits to the place so far (0 = before the first).
    pub visit: u32,
    /// `robot1`, `robot2`, ... or `group`.
    pub series: String,
    /// Proportional gain.
    pub kp: f64,
    /// Derivative gain.
    pub kd: f64,
}

/// Fig. 3: `kp`, `kd` of `figures.robots` robots against visits to one place (eq. 9), and the
/// group's (eq. 14), which is what the pivot's relay fold computes from their contributions.
pub fn gain_growth(config: &SwarmConfig, seed: u64) -> Result<Vec<GainPoint>, FoldError> {
    let phy = Phyletic::from_config(config);
    let f = &config.figures;
    let place = Place { ix: 0, iy: 0 };
    let mut robots: Vec<(RobotId, ChaCha8Rng, ConceptualMemory)> = RobotId::all(f.robots)
        .map(|id| {
            let stream = FIG3_STREAM_BASE + u64::from(id.get());
            let rng = ChaCha8Rng::seed_from_u64(derive_seed(seed, stream));
            (id, rng, ConceptualMemory::void())
        })
        .collect();
    let mut points = Vec::new();
    for visit in 0..=f.visits {
        let mut fold = RelayFold::new();
        for (robot, rng, memory) in robots.iter_mut() {
            if visit > 0 {
                memory.apply(&visit_place(&phy, memory, place, rng));
            }
            let g = memory.gains_at(&phy, place);
            points.push(GainPoint {
                visit,
                series: format!("robot{}", robot.get()),
                kp: g.kp,
                kd: g.kd,
            });
            fold.add(gains_only(*robot, g))?;
        }
        if let Some(g) = fold.group_gains() {
            points.push(GainPoint {
                visit,
                series: "group".to_string(),
                kp: g.kp,
                kd: g.kd,
            });
        }
    }
    Ok(points)
}

/// The gains of `series` at `visit` in Fig. 3's data.
pub fn gains_at(points: &[GainPoint], series: &str, visit: u32) -> Option<PlaceGains> {
    points
        .iter()
        .find(|p| p.series == series && p.visit == visit)
        .map(|p| PlaceGains { kp: p.kp, kd: p.kd })
}

/// How much a series fluctuates: the standard deviation of its per-visit steps over visits
/// `1..=until` (before saturation flattens every curve).
pub fn step_fluctuation(points: &[GainPoint], series: &str, until: u32, kd: bool) -> f64 {
    let values: Vec<f64> = (0..=until)
        .filter_map(|v| gains_at(points, series, v))
        .map(|g| if kd { g.kd } else { g.kp })
        .collect();
    let steps: Vec<f64> = values.windows(2).map(|w| w[1] - w[0]).collect();
    if steps.is_empty() {
        return 0.0;
    }
    let n = steps.len() as f64;
    let mean = steps.iter().sum::<f64>() / n;
    (steps.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / n).sqrt()
}

/// One heading response of Fig. 4.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HeadingResponse {
    /// The visit whose gains drive it.
    pub visit: u32,
    /// The gains.
    pub gains: PlaceGains,
    /// The reference heading.
    pub theta_ref: f64,
    /// `(t, theta)` samples.
    pub samples: Vec<(f64, f64)>,
    /// Where it settles, `kp * theta_ref / (kp + k)`.
    pub steady: f64,
    /// 2% settling time, seconds (`None`: not settled within the duration).
    pub settling_time: Option<f64>,
    /// Overshoot as a fraction of the step.
    pub overshoot: f64,
}

/// Fig. 4: the lead's heading response (eq. 8a) from `theta0` to `theta_ref`, driven by the
/// group gains at each of `figures.response_visits` (the lead steers with the group's gains).
pub fn heading_responses(config: &SwarmConfig, gains: &[GainPoint]) -> Vec<HeadingResponse> {
    responses_for(
        config,
        config
            .figures
            .response_visits
            .iter()
            .filter_map(|&v| gains_at(gains, "group", v).map(|g| (v, g))),
    )
}

/// Heading responses for given `(visit, gains)` pairs, as Fig. 4 draws them.
pub fn responses_for(
    config: &SwarmConfig,
    visits: impl IntoIterator<Item = (u32, PlaceGains)>,
) -> Vec<HeadingResponse> {
    let f = &config.figures;
    let spec = StepSpec {
        theta0: f.theta0,
        theta_ref: f.theta_ref,
        duration: f.response_duration,
        dt: config.swarm.physics_dt,
        sample_dt: 0.01,
    };
    visits
        .into_iter()
        .map(|(visit, g)| {
            let samples = heading_response(&config.plant, g.kp, g.kd, &spec);
            let steady = steady_heading(&config.plant, g.kp, f.theta_ref);
            HeadingResponse {
                visit,
                gains: g,
                theta_ref: f.theta_ref,
                settling_time: settling_time(&samples, steady, 0.02),
                overshoot: overshoot(&samples, steady),
                steady,
                samples,
            }
        })
        .collect()
}

/// Why figures could not be drawn from a recording.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FromRunError {
    /// No place was visited by every robot.
    #[error("no place was visited by every one of the {robots} robots")]
    NoCommonPlace {
        /// Robots in the recording.
        robots: usize,
    },
    /// A recorded gain was not finite.
    #[error(transparent)]
    Fold(#[from] FoldError),
}

/// Gains after each visit, by place, by robot.
type GainsByVisit = std::collections::BTreeMap<u32, PlaceGains>;
type GainsByPlace = std::collections::BTreeMap<(i32, i32), GainsByVisit>;

/// Where the figures of a run were drawn from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunPlace {
    /// The place every robot visited most.
    pub place: (i32, i32),
    /// The visits every robot made there.
    pub visits: u32,
    /// Of `figures.response_visits`, those the robots did not reach there: Fig. 4 leaves
    /// them out.
    pub missing: Vec<u32>,
}

/// Fig. 3 from a run: the place, its points, and the visits every robot made there.
pub type RunGains = ((i32, i32), Vec<GainPoint>, u32);

/// Per robot, by id: the gains the recording shows after each visit, by place.
type RecordedGains = std::collections::BTreeMap<u16, GainsByPlace>;

/// Fig. 3 from a recording: each robot's own gains after each of its visits to the place all of
/// them visited most, and the group's mean (eq. 14, formed by the same fold the pivot uses).
///
/// Returns the place, the points, and the visits every robot made there.
pub fn gains_from_run(
    config: &SwarmConfig,
    records: &[world_engine::recording::Record],
) -> Result<RunGains, FromRunError> {
    let series = recorded_gains(records);
    let Some((place, visits)) = most_shared_place(&series) else {
        return Err(FromRunError::NoCommonPlace {
            robots: series.len(),
        });
    };
    let points = gain_points(config, &series, place, visits)?;
    Ok((place, points, visits))
}

fn recorded_gains(records: &[world_engine::recording::Record]) -> RecordedGains {
    let mut series = RecordedGains::new();
    for r in records {
        let world_engine::recording::Record::Tick(t) = r else {
            continue;
        };
        for a in &t.actuations {
            series
                .entry(a.robot)
                .or_default()
                .entry(a.place)
                .or_default()
                .entry(a.place_visits)
                .or_insert(PlaceGains {
                    kp: a.own_kp,
                    kd: a.own_kd,
                });
        }
    }
    series
}

/// The place every robot visited, the most times by the robot that visited it least (then by
/// all visits there), and that least count.
fn most_shared_place(series: &RecordedGains) -> Option<((i32, i32), u32)> {
    let visits_of = |robot: &GainsByPlace, place| {
        robot
            .get(&place)
            .and_then(|v| v.keys().next_back().copied())
            .unwrap_or(0)
    };
    let places: std::collections::BTreeSet<(i32, i32)> =
        series.values().flat_map(|p| p.keys().copied()).collect();
    places
        .into_iter()
        .map(|place| {
            let least = series
                .values()
                .map(|r| visits_of(r, place))
                .min()
                .unwrap_or(0);
            let total: u32 = series.values().map(|r| visits_of(r, place)).sum();
            (place, least, total)
        })
        .filter(|&(_, least, _)| least > 0)
        .max_by_key(|&(place, least, total)| (least, total, std::cmp::Reverse(place)))
        .map(|(place, least, _)| (place, least))
}

/// Each robot's gains at `place` after visits 0 to `visits`, and the group's fold of them.
fn gain_points(
    config: &SwarmConfig,
    series: &RecordedGains,
    place: (i32, i32),
    visits: u32,
) -> Result<Vec<GainPoint>, FromRunError> {
    let g = &config.gains;
    let innate = PlaceGains {
        kp: g.kp0,
        kd: g.kd0,
    };
    let mut points = Vec::new();
    for visit in 0..=visits {
        let mut fold = RelayFold::new();
        for (&robot, places) in series {
            let gains = if visit == 0 {
                innate
            } else {
                // a visit the recording missed (its first tick) takes the gains it last knew
                places
                    .get(&place)
                    .and_then(|v| v.range(..=visit).next_back().map(|(_, g)| *g))
                    .unwrap_or(innate)
            };
            points.push(GainPoint {
                visit,
                series: format!("robot{robot}"),
                kp: gains.kp,
                kd: gains.kd,
            });
            if let Ok(id) = RobotId::new(robot) {
                fold.add(gains_only(id, gains))?;
            }
        }
        if let Some(gg) = fold.group_gains() {
            points.push(GainPoint {
                visit,
                series: "group".to_string(),
                kp: gg.kp,
                kd: gg.kd,
            });
        }
    }
    Ok(points)
}

/// The three figures' data for one seed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FigureData {
    /// The seed.
    pub seed: u64,
    /// Fig. 2.
    pub probability: Vec<ProbabilityTrial>,
    /// Fig. 3.
    pub gains: Vec<GainPoint>,
    /// Fig. 4.
    pub responses: Vec<HeadingResponse>,
}

impl FigureData {
    /// Draws all three from the model.
    pub fn from_model(config: &SwarmConfig, seed: u64) -> Result<Self, FoldError> {
        let gains = gain_growth(config, seed)?;
        Ok(Self {
            seed,
            probability: probability_trials(config, seed),
            responses: heading_responses(config, &gains),
            gains,
        })
    }

    /// Figs. 3 and 4 from a recording (Fig. 2 stays empty): gains learned at the place every
    /// robot visited most, and the heading responses their group's gains give at each of
    /// `figures.response_visits` the robots reached there.
    pub fn from_run(
        config: &SwarmConfig,
        records: &[world_engine::recording::Record],
    ) -> Result<(Self, RunPlace), FromRunError> {
        let (place, gains, visits) = gains_from_run(config, records)?;
        let missing = config
            .figures
            .response_visits
            .iter()
            .copied()
            .filter(|&v| v > visits)
            .collect();
        Ok((
            Self {
                seed: config.swarm.seed,
                probability: Vec::new(),
                responses: heading_responses(config, &gains),
                gains,
            },
            RunPlace {
                place,
                visits,
                missing,
            },
        ))
    }

    /// Fig. 2's data as CSV: `trial,p_sl,p_rsp`.
    pub fn fig2_csv(&self) -> String {
        let mut out = String::from("trial,p_sl,p_rsp\n");
        for t in &self.probability {
            out.push_str(&format!("{},{},{}\n", t.trial, t.p_sl, t.p_rsp));
        }
        out
    }

    /// Fig. 3's data as CSV: `visit,series,kp,kd`.
    pub fn fig3_csv(&self) -> String {
        gains_csv(&self.gains)
    }

    /// Fig. 4's data as CSV: `visit,t,theta`.
    pub fn fig4_csv(&self) -> String {
        responses_csv(&self.responses)
    }
}

/// Gains as Fig. 3's CSV.
pub fn gains_csv(points: &[GainPoint]) -> String {
    let mut out = String::from("visit,series,kp,kd\n");
    for p in points {
        out.push_str(&format!("{},{},{},{}\n", p.visit, p.series, p.kp, p.kd));
    }
    out
}

/// Responses as Fig. 4's CSV.
pub fn responses_csv(responses: &[HeadingResponse]) -> String {
    let mut out = String::from("visit,t,theta\n");
    for r in responses {
        for &(t, theta) in &r.samples {
            out.push_str(&format!("{},{:.2},{}\n", r.visit, t, theta));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> SwarmConfig {
        SwarmConfig::default()
    }

    fn first_one(trials: &[ProbabilityTrial]) -> Option<usize> {
        trials.iter().position(|t| t.p_rsp >= 1.0).map(|i| i + 1)
    }

    #[test]
    fn fig2_starts_low_reaches_one_and_dips() {
        let c = config();
        let trials = probability_trials(&c, c.swarm.seed);
        assert_eq!(trials.len(), 150);
        let first10 =
            |f: fn(&ProbabilityTrial) -> f64| trials[..10].iter().map(f).sum::<f64>() / 10.0;
        assert!(
            first10(|t| t.p_rsp) < 0.5,
            "P_rsp starts low: {}",
            first10(|t| t.p_rsp)
        );
        assert!(
            first10(|t| t.p_sl) < 0.5,
            "P_sl starts low: {}",
            first10(|t| t.p_sl)
        );
        for series in [
            |t: &ProbabilityTrial| t.p_rsp,
            |t: &ProbabilityTrial| t.p_sl,
        ] {
            let reached = trials
                .iter()
                .position(|t| series(t) >= 1.0)
                .expect("reaches 1");
            let dips = trials[reached..].iter().filter(|t| series(t) < 1.0).count();
            assert!(dips > 0, "no dip after reaching 1 at trial {}", reached + 1);
        }
    }

    #[test]
    fn fig2_over_200_seeds_matches_the_model_statement() {
        // docs/MODEL.md §2: first 10 about 0.35, last 20 about 1.0, first 1 around call 38
        let c = config();
        let mut first10 = 0.0;
        let mut last20 = 0.0;
        let mut firsts = Vec::new();
        for seed in 0..200 {
            let t = probability_trials(&c, seed);
            first10 += t[..10].iter().map(|t| t.p_rsp).sum::<f64>() / 10.0;
            last20 += t[130..].iter().map(|t| t.p_rsp).sum::<f64>() / 20.0;
            firsts.push(first_one(&t).unwrap_or(usize::MAX));
        }
        firsts.sort_unstable();
        let median = firsts[100];
        assert!(
            (0.30..0.40).contains(&(first10 / 200.0)),
            "{}",
            first10 / 200.0
        );
        assert!(last20 / 200.0 > 0.99, "{}", last20 / 200.0);
        assert!(
            (30..=46).contains(&median),
            "median first 1 at call {median}"
        );
    }

    #[test]
    fn fig3_starts_at_the_innate_gains_reaches_the_papers_and_saturates() {
        let c = config();
        let g = gain_growth(&c, c.swarm.seed).unwrap();
        for s in ["robot1", "robot2", "robot3", "group"] {
            assert_eq!(gains_at(&g, s, 0), Some(PlaceGains { kp: 2.5, kd: 0.5 }));
        }
        let at40 = gains_at(&g, "group", 40).unwrap();
        assert!(
            (at40.kp - 7.0).abs() < 0.6,
            "kp after 40 visits: {}",
            at40.kp
        );
        assert!(
            (at40.kd - 4.5).abs() < 0.5,
            "kd after 40 visits: {}",
            at40.kd
        );
        assert!(g.iter().all(|p| p.kp <= 9.0 && p.kd <= 5.0));
    }

    #[test]
    fn fig3_group_fluctuates_less_than_each_robot() {
        let c = config();
        let g = gain_growth(&c, c.swarm.seed).unwrap();
        for kd in [false, true] {
            let group = step_fluctuation(&g, "group", 40, kd);
            for r in ["robot1", "robot2", "robot3"] {
                let robot = step_fluctuation(&g, r, 40, kd);
                assert!(group < robot, "kd={kd}: group {group} vs {r} {robot}");
            }
        }
    }

    #[test]
    fn fig3_group_is_the_mean_of_the_robots() {
        let c = config();
        let g = gain_growth(&c, 3).unwrap();
        for v in [0, 1, 17, 60] {
            let robots: Vec<PlaceGains> = ["robot1", "robot2", "robot3"]
                .iter()
                .map(|s| gains_at(&g, s, v).unwrap())
                .collect();
            let group = gains_at(&g, "group", v).unwrap();
            assert_eq!(group.kp, robots.iter().map(|r| r.kp).sum::<f64>() / 3.0);
            assert_eq!(group.kd, robots.iter().map(|r| r.kd).sum::<f64>() / 3.0);
        }
    }

    #[test]
    fn fig4_settles_faster_with_every_visit_and_overshoots_less() {
        let c = config();
        let data = FigureData::from_model(&c, c.swarm.seed).unwrap();
        let r = &data.responses;
        assert_eq!(
            r.iter().map(|r| r.visit).collect::<Vec<_>>(),
            vec![1, 10, 20, 30]
        );
        let ts: Vec<f64> = r
            .iter()
            .map(|r| r.settling_time.expect("settles"))
            .collect();
        assert!(ts.windows(2).all(|w| w[1] < w[0]), "settling times {ts:?}");
        let os: Vec<f64> = r.iter().map(|r| r.overshoot).collect();
        assert!(os.windows(2).all(|w| w[1] < w[0]), "overshoots {os:?}");
        for resp in r {
            assert_eq!(resp.samples[0], (0.0, 0.04));
        }
    }

    #[test]
    fn fig4_holds_for_many_seeds() {
        let c = config();
        for seed in 0..50 {
            let data = FigureData::from_model(&c, seed).unwrap();
            let ts: Vec<f64> = data
                .responses
                .iter()
                .map(|r| r.settling_time.unwrap())
                .collect();
            assert!(ts.windows(2).all(|w| w[1] < w[0]), "seed {seed}: {ts:?}");
        }
    }

    #[test]
    fn the_same_seed_gives_the_same_data_byte_for_byte() {
        let c = config();
        let a = FigureData::from_model(&c, 11).unwrap();
        let b = FigureData::from_model(&c, 11).unwrap();
        assert_eq!(a.fig2_csv(), b.fig2_csv());
        assert_eq!(a.fig3_csv(), b.fig3_csv());
        assert_eq!(a.fig4_csv(), b.fig4_csv());
        let other = FigureData::from_model(&c, 12).unwrap();
        assert_ne!(a.fig2_csv(), other.fig2_csv());
        assert_ne!(a.fig3_csv(), other.fig3_csv());
    }
}
