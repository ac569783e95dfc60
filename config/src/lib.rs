//! The one typed configuration of a CIRBA swarm.
//!
//! Every constant and default of the model (docs/MODEL.md) lives in `config/swarm.toml`, which is
//! compiled into this crate. A user's file is laid over it: it names only what it changes, a key
//! the defaults do not have is an error, and the result is validated as a whole, with errors
//! that name the field and the rule it breaks.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

mod figures;
mod group;
mod hosts;
mod modes;
mod robot;
mod validate;
mod world;

pub use figures::FigureParams;
pub use group::{FormationParams, LivenessParams, MemoryParams, SwarmSettings};
pub use hosts::{DEFAULT_GATEWAY_PORT, HostEntry, HostLayout, MAX_HOST_NAME_LEN};
pub use modes::{ClockMode, MoodSource, RobotScheduling, WaitMode};
pub use robot::{
    DecisionParams, EnergyParams, GainParams, MotionParams, PlantParams, ReflexParams, SenseParams,
};
pub use world::{ArenaParams, CallParams, HomeBase, LightMove, LightSource, Obstacle};

/// The default configuration, as kept in the repository.
pub const DEFAULT_TOML: &str = include_str!("../swarm.toml");

pub use ipc_types::MAX_ROBOTS;

/// An independent seed for stream `stream` (a robot's id, a figure's series) of seed `base`.
///
/// SplitMix64 of the pair, so that neighbouring ids give unrelated streams.
pub fn derive_seed(base: u64, stream: u64) -> u64 {
    let mut z = base ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Why a configuration could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read configuration {path}: {cause}")]
    Read {
        /// The file asked for.
        path: PathBuf,
        /// What the OS said.
        cause: std::io::Error,
    },
    /// The text is not TOML.
    #[error("{origin} is not valid TOML: {message}")]
    Syntax {
        /// Where the text came from.
        origin: String,
        /// The parser's account, with line and column.
        message: String,
    },
    /// A key that no setting has.
    #[error("{origin}: `{field}` is not a setting (known here: {known})")]
    UnknownKey {
        /// Where the text came from.
        origin: String,
        /// Dotted path of the key.
        field: String,
        /// The keys that exist at that level.
        known: String,
    },
    /// A value of the wrong type or shape.
    #[error("{origin}: `{field}`: {message}")]
    Shape {
        /// Where the text came from.
        origin: String,
        /// Dotted path of the value.
        field: String,
        /// What is wrong with it.
        message: String,
    },
    /// A value that breaks a rule of the model.
    #[error("{origin}: {field} = {value} {rule}")]
    Invalid {
        /// Where the configuration came from.
        origin: String,
        /// Dotted path of the value.
        field: String,
        /// The value as given.
        value: String,
        /// The rule, phrased to follow the value.
        rule: String,
    },
}

impl ConfigError {
    /// The same error, saying it came from `origin` (a rule is checked without knowing where
    /// the values were read).
    pub(crate) fn with_origin(self, origin: &str) -> Self {
        match self {
            ConfigError::Invalid {
                field, value, rule, ..
            } => ConfigError::Invalid {
                origin: origin.to_string(),
                field,
                value,
                rule,
            },
            other => other,
        }
    }
}

/// The whole configuration of a swarm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwarmConfig {
    /// Lights moved during the run.
    pub light_moves: Vec<LightMove>,
    /// The swarm and its clock.
    pub swarm: SwarmSettings,
    /// Heartbeats and their deadline.
    pub liveness: LivenessParams,
    /// Keeping what is learned.
    pub memory: MemoryParams,
    /// The body.
    pub plant: PlantParams,
    /// Gains per place.
    pub gains: GainParams,
    /// Decisions and learning.
    pub decision: DecisionParams,
    /// Sensors.
    pub senses: SenseParams,
    /// Speeds and steering.
    pub motion: MotionParams,
    /// The escape reflex.
    pub reflex: ReflexParams,
    /// Energy and feeding.
    pub energy: EnergyParams,
    /// Home calls.
    pub calls: CallParams,
    /// The home base.
    pub home: HomeBase,
    /// The arena.
    pub arena: ArenaParams,
    /// Light sources.
    pub lights: Vec<LightSource>,
    /// Obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Formation and group protocol.
    pub formation: FormationParams,
    /// The paper's figures.
    pub figures: FigureParams,
}

impl Default for SwarmConfig {
    fn default() -> Self {
        // The embedded defaults are part of the program, checked by a unit test; they are not input.
        Self::from_toml(DEFAULT_TOML, "the built-in defaults")
            .expect("the built-in config/swarm.toml is valid")
    }
}

impl SwarmConfig {
    /// The liveness timings this swarm keeps: `[liveness]` as written for up to
    /// [`LivenessParams::ROBOTS_AS_WRITTEN`] robots, stretched for a larger swarm
    /// ([`LivenessParams::for_swarm`]). Every process reads its timings from here.
    pub fn liveness(&self) -> LivenessParams {
        self.liveness.for_swarm(self.swarm.robots)
    }

    /// Reads `path`, lays it over the defaults and validates the result.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|cause| ConfigError::Read {
            path: path.to_path_buf(),
            cause,
        })?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// Loads `path` when given, the defaults otherwise.
    pub fn load_or_default(path: Option<&Path>) -> Result<Self, ConfigError> {
        match path {
            Some(p) => Self::load(p),
            None => Ok(Self::default()),
        }
    }

    /// Lays `text` (TOML, from `origin`) over the defaults and validates the result.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let syntax = |origin: &str, e: toml::de::Error| ConfigError::Syntax {
            origin: origin.to_string(),
            message: e.to_string().trim_end().to_string(),
        };
        let overlay: toml::Table = text.parse().map_err(|e| syntax(origin, e))?;
        let mut merged: toml::Table = DEFAULT_TOML
            .parse()
            .map_err(|e| syntax("the built-in defaults", e))?;
        overlay_table(&mut merged, overlay, "", origin)?;
        let config: SwarmConfig =
            serde_path_to_error::deserialize(merged).map_err(|e| ConfigError::Shape {
                origin: origin.to_string(),
                field: e.path().to_string(),
                // toml appends its own "in `path`" line; the path is already given
                message: e
                    .inner()
                    .to_string()
                    .lines()
                    .next()
                    .unwrap_or("")
                    .to_string(),
            })?;
        config.validate().map_err(|e| e.with_origin(origin))?;
        Ok(config)
    }

    /// The configuration as TOML, complete (every key), for a run's record.
    pub fn to_toml(&self) -> String {
        // Serialising plain structs of numbers, strings and arrays cannot fail.
        toml::to_string(self).unwrap_or_default()
    }

    /// Seconds of one control tick.
    pub fn control_dt(&self) -> f64 {
        1.0 / self.swarm.control_hz
    }

    /// Physics substeps per control tick.
    pub fn substeps(&self) -> u32 {
        (self.control_dt() / self.swarm.physics_dt).round() as u32
    }
}

/// Lays `overlay` onto `base`, refusing keys that `base` does not have.
fn overlay_table(
    base: &mut toml::Table,
    overlay: toml::Table,
    prefix: &str,
    origin: &str,
) -> Result<(), ConfigError> {
    for (key, value) in overlay {
        let field = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        match base.get_mut(&key) {
            None => {
                return Err(ConfigError::UnknownKey {
                    origin: origin.to_string(),
                    field,
                    known: base.keys().cloned().collect::<Vec<_>>().join(", "),
                });
            }
            Some(toml::Value::Table(inner)) => match value {
                toml::Value::Table(over) => overlay_table(inner, over, &field, origin)?,
                other => {
                    return Err(ConfigError::Shape {
                        origin: origin.to_string(),
                        field,
                        message: format!("must be a table, found {}", other.type_str()),
                    });
                }
            },
            Some(slot) => *slot = value,
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        match SwarmConfig::from_toml(text, "test.toml") {
            Ok(_) => panic!("accepted: {text}"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn derived_seeds_differ_per_stream_and_repeat() {
        assert_eq!(derive_seed(7, 1), derive_seed(7, 1));
        assert_ne!(derive_seed(7, 1), derive_seed(7, 2));
        assert_ne!(derive_seed(7, 1), derive_seed(8, 1));
    }

    #[test]
    fn defaults_load_and_hold_the_papers_values() {
        let c = SwarmConfig::default();
        assert_eq!(c.swarm.robots, 3);
        assert_eq!(
            (c.gains.kp0, c.gains.kd0, c.gains.kps, c.gains.kds),
            (2.5, 0.5, 9.0, 5.0)
        );
        assert_eq!(c.plant.spring, 0.1);
        assert_eq!(c.substeps(), 10);
        assert_eq!(c.lights.len(), 1);
        assert_eq!(c.obstacles.len(), 2);
        assert_eq!(c.swarm.scheduling, RobotScheduling::Batch);
    }

    #[test]
    fn an_overlay_changes_only_what_it_names() {
        let c = SwarmConfig::from_toml("[swarm]\nrobots = 5\n", "t").unwrap();
        assert_eq!(c.swarm.robots, 5);
        assert_eq!(c.swarm.seed, SwarmConfig::default().swarm.seed);
    }

    #[test]
    fn arrays_are_replaced_whole() {
        let c = SwarmConfig::from_toml(
            "[[obstacles]]\nshape = \"box\"\nx = 5.0\ny = 5.0\nwidth = 1.0\nheight = 2.0\n",
            "t",
        )
        .unwrap();
        assert_eq!(
            c.obstacles,
            vec![Obstacle::Box {
                x: 5.0,
                y: 5.0,
                width: 1.0,
                height: 2.0
            }]
        );
    }

    #[test]
    fn round_trips_through_its_own_toml() {
        let c = SwarmConfig::default();
        let again = SwarmConfig::from_toml(&c.to_toml(), "t").unwrap();
        assert_eq!(c, again);
    }

    #[test]
    fn kp0_not_above_spring_is_refused_naming_the_field_and_why() {
        let e = err("[gains]\nkp0 = 0.05\nkd0 = 0.01\n");
        assert!(e.contains("gains.kp0 = 0.05"), "{e}");
        assert!(e.contains("plant.spring (k) = 0.1"), "{e}");
        assert!(e.contains("cannot turn"), "{e}");
    }

    #[test]
    fn kp0_not_above_kd0_is_refused() {
        let e = err("[gains]\nkd0 = 2.5\n");
        assert!(
            e.contains("gains.kp0 = 2.5 must exceed gains.kd0 = 2.5"),
            "{e}"
        );
    }

    #[test]
    fn a_saturation_below_its_start_is_refused() {
        assert!(err("[gains]\nkps = 2.0\n").contains("gains.kps = 2 is a saturation"));
        assert!(err("[gains]\nkds = 0.4\n").contains("gains.kds = 0.4 is a saturation"));
    }

    #[test]
    fn nan_and_infinities_are_refused() {
        assert!(err("[plant]\nmass = nan\n").contains("plant.mass = NaN is not a finite number"));
        assert!(err("[plant]\ndamping = inf\n").contains("plant.damping = inf is not a finite"));
        assert!(err("[decision]\nlearning_rate = -inf\n").contains("decision.learning_rate"));
    }

    #[test]
    fn non_positive_constants_are_refused() {
        assert!(err("[plant]\nmass = 0.0\n").contains("plant.mass = 0 must be positive"));
        assert!(err("[arena]\nwidth = -3.0\n").contains("arena.width = -3 must be positive"));
        assert!(err("[energy]\ndecay = 0.0\n").contains("energy.decay = 0 must be positive"));
    }

    #[test]
    fn negative_sizes_are_refused_at_the_type() {
        let e = err("[swarm]\nrobots = -2\n");
        assert!(e.contains("`swarm.robots`"), "{e}");
    }

    #[test]
    fn values_beyond_their_range_are_refused_before_the_physics_can_diverge() {
        let e = err("[plant]\nmass = 1e-300\n");
        assert!(
            e.contains("plant.mass = 0.000000") || e.contains("plant.mass = 1e-300"),
            "{e}"
        );
        assert!(e.contains("may not be below 0.001"), "{e}");
        let e = err("[gains]\nkp0 = 1e308\n");
        assert!(
            e.contains("gains.kp0") && e.contains("may not exceed 1000"),
            "{e}"
        );
        // within each range, but together beyond what the 1 ms RK4 substep integrates
        let e = err("[plant]\nmass = 0.002\n[gains]\nkps = 900.0\nkds = 900.0\n");
        assert!(
            e.contains("plant.mass = 0.002") && e.contains("would diverge"),
            "{e}"
        );
        assert!(err("[motion]\nmax_speed = 1e9\n").contains("motion.max_speed"));
        assert!(
            err("[swarm]\nanswer_deadline_ms = 99999999\n").contains("swarm.answer_deadline_ms")
        );
        let e = err("[liveness]\nresync_ms = 50\n");
        assert!(
            e.contains("liveness.resync_ms = 50 must exceed liveness.heartbeat_ms = 50"),
            "{e}"
        );
    }

    #[test]
    fn robot_count_is_bounded() {
        assert!(
            err("[swarm]\nrobots = 0\n").contains("swarm.robots = 0 must be between 1 and 256")
        );
        assert!(err("[swarm]\nrobots = 257\n").contains("swarm.robots = 257"));
    }

    #[test]
    fn a_larger_swarm_stretches_its_liveness_timings_in_proportion() {
        let small = SwarmConfig::from_toml("[swarm]\nrobots = 16\n", "t").expect("valid");
        assert_eq!(
            small.liveness(),
            small.liveness,
            "as written up to 16 robots"
        );
        let large = SwarmConfig::from_toml("[swarm]\nrobots = 256\n", "t").expect("valid");
        let l = large.liveness();
        let written = large.liveness;
        assert_eq!(
            (l.heartbeat_ms, l.deadline_ms, l.resync_ms),
            (
                written.heartbeat_ms * 16,
                written.deadline_ms * 16,
                written.resync_ms * 16
            )
        );
        assert_eq!(LivenessParams::stretch(17), 2);
        assert_eq!(LivenessParams::stretch(1), 1);
    }

    #[test]
    fn unknown_keys_are_refused_with_their_path() {
        let e = err("[gains]\nkp1 = 3.0\n");
        assert!(e.contains("`gains.kp1` is not a setting"), "{e}");
        assert!(e.contains("kp0"), "lists the known keys: {e}");
        let e = err("[gainz]\nkp0 = 3.0\n");
        assert!(e.contains("`gainz` is not a setting"), "{e}");
        let e = err("[[lights]]\nx = 1.0\ny = 1.0\nintensity = 1.0\nd0 = 1.0\nhue = 3\n");
        assert!(e.contains("lights[0]") && e.contains("hue"), "{e}");
    }

    #[test]
    fn wrong_types_name_the_field() {
        let e = err("[swarm]\nclock = \"sundial\"\n");
        assert!(e.contains("`swarm.clock`"), "{e}");
        let e = err("[plant]\nmass = \"heavy\"\n");
        assert!(e.contains("`plant.mass`"), "{e}");
        let e = err("[swarm]\nscheduling = \"fifo\"\n");
        assert!(
            e.contains("`swarm.scheduling`") && e.contains("batch"),
            "{e}"
        );
        let e = err("plant = 3\n");
        assert!(e.contains("`plant`: must be a table"), "{e}");
    }

    #[test]
    fn text_that_is_not_toml_is_refused_with_its_origin() {
        let e = err("[swarm\nrobots = 3\n");
        assert!(e.starts_with("test.toml is not valid TOML"), "{e}");
    }

    #[test]
    fn a_missing_file_names_the_path() {
        let e = SwarmConfig::load(Path::new("/nonexistent/swarm.toml")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/swarm.toml"), "{e}");
    }

    #[test]
    fn modes_print_as_the_configuration_spells_them() {
        fn spelled<T: Serialize + std::fmt::Display>(value: T) {
            let serde = toml::Value::try_from(&value).expect("a mode serializes");
            assert_eq!(serde.as_str(), Some(value.to_string().as_str()));
        }
        [ClockMode::Lockstep, ClockMode::Realtime]
            .into_iter()
            .for_each(spelled);
        [MoodSource::Seeded, MoodSource::Entropy]
            .into_iter()
            .for_each(spelled);
        [WaitMode::Event, WaitMode::Spin]
            .into_iter()
            .for_each(spelled);
        [RobotScheduling::Batch, RobotScheduling::Normal]
            .into_iter()
            .for_each(spelled);
    }

    #[test]
    fn the_os_reason_is_said_once_even_down_the_source_chain() {
        let e = SwarmConfig::load(Path::new("/nonexistent/swarm.toml")).unwrap_err();
        assert!(e.to_string().contains("os error 2"), "{e}");
        assert!(std::error::Error::source(&e).is_none(), "{e}");
    }

    #[test]
    fn physics_step_must_divide_the_control_period() {
        let e = err("[swarm]\nphysics_dt = 0.003\n");
        assert!(e.contains("swarm.physics_dt = 0.003 must divide"), "{e}");
    }

    #[test]
    fn probabilities_must_be_probabilities() {
        let e = err("[calls]\nreward_probability = 1.5\n");
        assert!(
            e.contains("calls.reward_probability = 1.5 is a probability"),
            "{e}"
        );
        assert!(err("[decision]\nmood_weight = 0.0\n").contains("decision.mood_weight = 0"));
        assert!(err("[decision]\nact_threshold = 1.0\n").contains("decision.act_threshold = 1"));
    }

    #[test]
    fn places_must_lie_in_the_arena() {
        let e = err("[home]\nx = 11.0\n");
        assert!(e.contains("home.x = 11 must lie inside the arena"), "{e}");
        let e = err("[[lights]]\nx = 1.0\ny = -1.0\nintensity = 1.0\nd0 = 1.0\n");
        assert!(e.contains("lights[0].y = -1"), "{e}");
    }

    #[test]
    fn at_least_one_light() {
        let e = err("lights = []\n");
        assert!(
            e.contains("lights = [] must hold at least one light"),
            "{e}"
        );
    }

    #[test]
    fn overlapping_geometry_is_refused() {
        let e = err("[formation]\nspacing = 0.1\n");
        assert!(e.contains("formation.spacing = 0.1"), "{e}");
        let e = err("[arena]\nstart_spacing = 0.1\n");
        assert!(e.contains("arena.start_spacing = 0.1"), "{e}");
    }

    #[test]
    fn the_figure_visits_must_be_ordered_and_in_range() {
        let e = err("[figures]\nresponse_visits = [10, 1]\n");
        assert!(e.contains("figures.response_visits = [10, 1]"), "{e}");
        let e = err("[figures]\nresponse_visits = [1, 100]\n");
        assert!(e.contains("within 1..=60"), "{e}");
    }

    #[test]
    fn the_heartbeat_deadline_must_exceed_its_period() {
        let e = err("[liveness]\ndeadline_ms = 40\n");
        assert!(
            e.contains("liveness.deadline_ms = 40 must exceed liveness.heartbeat_ms = 50"),
            "{e}"
        );
    }

    #[test]
    fn a_light_move_must_name_a_light_inside_the_arena() {
        let ok = SwarmConfig::from_toml(
            "light_moves = [{ at = 5.0, light = 0, x = 2.0, y = 2.0 }]\n",
            "t",
        );
        assert_eq!(ok.unwrap().light_moves.len(), 1);
        let e = err("light_moves = [{ at = 5.0, light = 3, x = 2.0, y = 2.0 }]\n");
        assert!(e.contains("light_moves[0].light = 3 names no light"), "{e}");
        let e = err("light_moves = [{ at = 5.0, light = 0, x = 20.0, y = 2.0 }]\n");
        assert!(e.contains("light_moves[0].x = 20"), "{e}");
    }

    #[test]
    fn calls_may_not_overlap() {
        let e = err("[calls]\nwindow = 40.0\n");
        assert!(
            e.contains("calls.window = 40 may not exceed calls.period = 30"),
            "{e}"
        );
    }
}
