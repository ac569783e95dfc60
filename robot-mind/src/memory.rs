//! The memory layers of one robot (docs/MODEL.md §1).
//!
//! - [`Phyletic`]: innate, loaded from the configuration and read-only afterwards.
//! - [`ConceptualMemory`]: learned from a void start; every change to it is a [`Learned`]
//!   record, so that it can be journaled, replayed and persisted without loss.
//! - working memory lives with the cognition ([`crate::WorkingMemory`]) and is not persisted.

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};
use swarm_config::{
    DecisionParams, FormationParams, GainParams, HomeBase, MotionParams, PlantParams, ReflexParams,
    SenseParams, SwarmConfig,
};

/// Innate knowledge: thresholds, reflex rules, initial and saturation gains, plant constants,
/// learning resolutions and where home is. It never changes while the robot lives.
#[derive(Debug, Clone, PartialEq)]
pub struct Phyletic {
    plant: PlantParams,
    gains: GainParams,
    decision: DecisionParams,
    senses: SenseParams,
    motion: MotionParams,
    reflex: ReflexParams,
    home: HomeBase,
    formation: FormationParams,
}

impl Phyletic {
    /// The innate layer of a robot born under `config`.
    pub fn from_config(config: &SwarmConfig) -> Self {
        Self {
            plant: config.plant,
            gains: config.gains,
            decision: config.decision,
            senses: config.senses,
            motion: config.motion,
            reflex: config.reflex,
            home: config.home,
            formation: config.formation,
        }
    }

    /// Plant constants `m`, `k`, `c`.
    pub fn plant(&self) -> &PlantParams {
        &self.plant
    }

    /// Initial and saturation gains, and the learning resolutions of eq. 9.
    pub fn gains(&self) -> &GainParams {
        &self.gains
    }

    /// Mood weight, learning resolution and thresholds of eq. 3 and 4.
    pub fn decision(&self) -> &DecisionParams {
        &self.decision
    }

    /// Happiness and hunger thresholds, eye geometry.
    pub fn senses(&self) -> &SenseParams {
        &self.senses
    }

    /// Speeds and steering.
    pub fn motion(&self) -> &MotionParams {
        &self.motion
    }

    /// The stuck reflex.
    pub fn reflex(&self) -> &ReflexParams {
        &self.reflex
    }

    /// Where home is.
    pub fn home(&self) -> &HomeBase {
        &self.home
    }

    /// How to hold a formation slot.
    pub fn formation(&self) -> &FormationParams {
        &self.formation
    }

    /// The place (grid cell) that holds position `(x, y)`.
    pub fn place_of(&self, x: f64, y: f64) -> Place {
        Place::of(x, y, self.gains.cell_size)
    }
}

/// A place: a cell of the square grid of side `cell_size`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Place {
    /// Column, `floor(x / cell_size)`.
    pub ix: i32,
    /// Row, `floor(y / cell_size)`.
    pub iy: i32,
}

impl Place {
    /// The cell that holds `(x, y)`.
    pub fn of(x: f64, y: f64, cell_size: f64) -> Place {
        Place {
            ix: (x / cell_size).floor() as i32,
            iy: (y / cell_size).floor() as i32,
        }
    }
}

/// The gains learned for one place (eq. 9).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlaceGains {
    /// Proportional gain.
    pub kp: f64,
    /// Derivative gain.
    pub kd: f64,
}

/// Conceptual, perceptual: what the robot has learned about the world.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PerceptualMemory {
    /// `P_exp_light`: times it was fed by light.
    pub p_exp_light: f64,
    /// `P_exp_call`: its experience of answering home calls.
    pub p_exp_call: f64,
    /// Places where it met an obstacle.
    pub obstacles: BTreeSet<Place>,
    /// Visits per place.
    pub visits: BTreeMap<Place, u32>,
}

/// Conceptual, executive: how it has learned to act.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ExecutiveMemory {
    /// Gains per place.
    pub gains: BTreeMap<Place, PlaceGains>,
}

/// The conceptual layer: learned, starts void, persisted.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ConceptualMemory {
    /// What it knows.
    pub perceptual: PerceptualMemory,
    /// How it acts.
    pub executive: ExecutiveMemory,
}

/// One change of conceptual memory, carrying the values after the change.
///
/// Carrying results rather than increments makes replay idempotent and independent of the
/// random draws that produced them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Learned {
    /// It was fed by light: `P_exp_light` is now this.
    LightExperience {
        /// The new `P_exp_light`.
        p_exp_light: f64,
    },
    /// It came home after answering a call: `P_exp_call` is now this.
    CallExperience {
        /// Whether it was fed.
        fed: bool,
        /// The new `P_exp_call`.
        p_exp_call: f64,
    },
    /// It met an obstacle at a place it had not met one before.
    ObstacleMet {
        /// Where.
        place: Place,
    },
    /// It entered a place: its visit count and gains there are now these.
    PlaceVisited {
        /// Which place.
        place: Place,
        /// Visits so far, this one included.
        visits: u32,
        /// Gains after this visit.
        gains: PlaceGains,
    },
}

impl ConceptualMemory {
    /// The void memory a robot is born with.
    pub fn void() -> Self {
        Self::default()
    }

    /// Whether nothing has been learned yet.
    pub fn is_void(&self) -> bool {
        *self == Self::default()
    }

    /// Takes one change into memory.
    pub fn apply(&mut self, change: &Learned) {
        match *change {
            Learned::LightExperience { p_exp_light } => self.perceptual.p_exp_light = p_exp_light,
            Learned::CallExperience { p_exp_call, .. } => self.perceptual.p_exp_call = p_exp_call,
            Learned::ObstacleMet { place } => {
                self.perceptual.obstacles.insert(place);
            }
            Learned::PlaceVisited {
                place,
                visits,
                gains,
            } => {
                self.perceptual.visits.insert(place, visits);
                self.executive.gains.insert(place, gains);
            }
        }
    }

    /// `P_exp_light`.
    pub fn p_exp_light(&self) -> f64 {
        self.perceptual.p_exp_light
    }

    /// `P_exp_call`.
    pub fn p_exp_call(&self) -> f64 {
        self.perceptual.p_exp_call
    }

    /// Visits to `place` so far.
    pub fn visits(&self, place: Place) -> u32 {
        self.perceptual.visits.get(&place).copied().unwrap_or(0)
    }

    /// The gains at `place`: learned ones held within the innate saturation, or the innate
    /// `kp0`, `kd0` of a place never visited.
    pub fn gains_at(&self, phyletic: &Phyletic, place: Place) -> PlaceGains {
        let g = phyletic.gains();
        match self.executive.gains.get(&place) {
            // the innate saturation bounds what was learned, also under other bounds before
            Some(learned) => PlaceGains {
                kp: learned.kp.max(g.kp0).min(g.kps),
                kd: learned.kd.max(g.kd0).min(g.kds),
            },
            None => PlaceGains {
                kp: g.kp0,
                kd: g.kd0,
            },
        }
    }

    /// The most-visited place and its count (ties: the lowest place).
    pub fn most_visited(&self) -> Option<(Place, u32)> {
        self.perceptual.visits.iter().fold(
            None,
            |best: Option<(Place, u32)>, (&p, &n)| match best {
                Some((_, bn)) if bn >= n => best,
                _ => Some((p, n)),
            },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn places_are_grid_cells() {
        assert_eq!(Place::of(0.0, 0.0, 0.5), Place { ix: 0, iy: 0 });
        assert_eq!(Place::of(0.49, 0.51, 0.5), Place { ix: 0, iy: 1 });
        assert_eq!(Place::of(-0.01, 2.0, 0.5), Place { ix: -1, iy: 4 });
    }

    #[test]
    fn memory_starts_void_and_replays_its_changes() {
        let mut m = ConceptualMemory::void();
        assert!(m.is_void());
        let p = Place { ix: 2, iy: 3 };
        let changes = [
            Learned::LightExperience { p_exp_light: 1.0 },
            Learned::PlaceVisited {
                place: p,
                visits: 1,
                gains: PlaceGains { kp: 2.6, kd: 0.6 },
            },
            Learned::CallExperience {
                fed: true,
                p_exp_call: 1.0,
            },
            Learned::ObstacleMet { place: p },
        ];
        for c in &changes {
            m.apply(c);
        }
        assert!(!m.is_void());
        assert_eq!(m.p_exp_light(), 1.0);
        assert_eq!(m.p_exp_call(), 1.0);
        assert_eq!(m.visits(p), 1);
        assert!(m.perceptual.obstacles.contains(&p));
        // replaying the same records again changes nothing: they carry results
        let before = m.clone();
        for c in &changes {
            m.apply(c);
        }
        assert_eq!(m, before);
    }

    #[test]
    fn unvisited_places_have_the_innate_gains() {
        let phy = Phyletic::from_config(&SwarmConfig::default());
        let m = ConceptualMemory::void();
        assert_eq!(
            m.gains_at(&phy, Place { ix: 0, iy: 0 }),
            PlaceGains { kp: 2.5, kd: 0.5 }
        );
    }

    #[test]
    fn most_visited_prefers_the_highest_count() {
        let mut m = ConceptualMemory::void();
        let g = PlaceGains { kp: 3.0, kd: 1.0 };
        for (ix, visits) in [(0, 2), (1, 5), (2, 5), (3, 1)] {
            m.apply(&Learned::PlaceVisited {
                place: Place { ix, iy: 0 },
                visits,
                gains: g,
            });
        }
        assert_eq!(m.most_visited(), Some((Place { ix: 1, iy: 0 }, 5)));
    }

    #[test]
    fn conceptual_memory_survives_serialisation() {
        let mut m = ConceptualMemory::void();
        m.apply(&Learned::PlaceVisited {
            place: Place { ix: -3, iy: 7 },
            visits: 4,
            gains: PlaceGains { kp: 3.3, kd: 1.2 },
        });
        m.apply(&Learned::LightExperience { p_exp_light: 5.0 });
        let bytes = postcard::to_allocvec(&m).unwrap();
        let back: ConceptualMemory = postcard::from_bytes(&bytes).unwrap();
        assert_eq!(m, back);
    }
}
