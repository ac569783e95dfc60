//! Decisions (eq. 3, 4) and learning (docs/MODEL.md §2, eq. 9): pure functions of the memory
//! layers and of random draws taken from a generator the caller owns.

use rand::{Rng, RngExt};

use crate::memory::{ConceptualMemory, Learned, Phyletic, Place, PlaceGains};

/// A fresh mood `M ~ U(0,1)`, drawn at every decision.
pub fn draw_mood(rng: &mut impl Rng) -> f64 {
    rng.random::<f64>()
}

/// Eq. 3: `P_sl = clamp(w_m * M + P_exp_light * dL, 0, 1)`.
pub fn p_search_light(phyletic: &Phyletic, memory: &ConceptualMemory, mood: f64) -> f64 {
    let d = phyletic.decision();
    (d.mood_weight * mood + memory.p_exp_light() * d.learning_rate).clamp(0.0, 1.0)
}

/// Eq. 4: `P_rsp = clamp(w_m * M + P_exp_call * dL, 0, 1)`.
pub fn p_respond(phyletic: &Phyletic, memory: &ConceptualMemory, mood: f64) -> f64 {
    let d = phyletic.decision();
    (d.mood_weight * mood + memory.p_exp_call() * d.learning_rate).clamp(0.0, 1.0)
}

/// Whether probability `p` means act: strictly above the threshold, as the paper says of `P_rsp`.
pub fn acts(phyletic: &Phyletic, p: f64) -> bool {
    p > phyletic.decision().act_threshold
}

/// Being fed by light raises `P_exp_light` by one, whatever the robot was doing.
pub fn learn_light(memory: &ConceptualMemory) -> Learned {
    Learned::LightExperience {
        p_exp_light: memory.p_exp_light() + 1.0,
    }
}

/// Coming home after a positive response: fed raises `P_exp_call` by one, not fed lowers it by
/// `unlearn_penalty`; it never falls below `p_exp_min`.
pub fn learn_call(phyletic: &Phyletic, memory: &ConceptualMemory, fed: bool) -> Learned {
    let d = phyletic.decision();
    let change = if fed { 1.0 } else { -d.unlearn_penalty };
    Learned::CallExperience {
        fed,
        p_exp_call: (memory.p_exp_call() + change).max(d.p_exp_min),
    }
}

/// Eq. 9 on entering `place`: `kp += s1 * U`, `kd += s2 * U`, each up to its saturation.
///
/// Draws two numbers from `rng` on every visit (also when saturated), so the stream of draws
/// does not depend on what was learned.
pub fn visit_place(
    phyletic: &Phyletic,
    memory: &ConceptualMemory,
    place: Place,
    rng: &mut impl Rng,
) -> Learned {
    let g = phyletic.gains();
    let before = memory.gains_at(phyletic, place);
    let (u1, u2) = (rng.random::<f64>(), rng.random::<f64>());
    Learned::PlaceVisited {
        place,
        visits: memory.visits(place).saturating_add(1),
        gains: PlaceGains {
            kp: (before.kp + g.s1 * u1).min(g.kps),
            kd: (before.kd + g.s2 * u2).min(g.kds),
        },
    }
}

/// A bump at `place` is remembered once per place.
pub fn meet_obstacle(memory: &ConceptualMemory, place: Place) -> Option<Learned> {
    (!memory.perceptual.obstacles.contains(&place)).then_some(Learned::ObstacleMet { place })
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand::rngs::ChaCha8Rng;
    use swarm_config::SwarmConfig;

    use super::*;

    fn phy() -> Phyletic {
        Phyletic::from_config(&SwarmConfig::default())
    }

    fn memory(p_exp_light: f64, p_exp_call: f64) -> ConceptualMemory {
        let mut m = ConceptualMemory::void();
        m.apply(&Learned::LightExperience { p_exp_light });
        m.apply(&Learned::CallExperience {
            fed: true,
            p_exp_call,
        });
        m
    }

    #[test]
    fn eq3_by_hand() {
        // 0.6 * 0.5 + 4 * 0.05 = 0.5: not above the threshold, so the robot keeps wandering
        let p = p_search_light(&phy(), &memory(4.0, 0.0), 0.5);
        assert!((p - 0.5).abs() < 1e-12);
        assert!(!acts(&phy(), p));
        // 0.6 * 0.75 + 4 * 0.05 = 0.65: search
        let p = p_search_light(&phy(), &memory(4.0, 0.0), 0.75);
        assert!((p - 0.65).abs() < 1e-12);
        assert!(acts(&phy(), p));
        // saturates at 1
        assert_eq!(p_search_light(&phy(), &memory(30.0, 0.0), 0.9), 1.0);
    }

    #[test]
    fn eq4_by_hand() {
        // 0.6 * 0.25 + 7 * 0.05 = 0.5
        let p = p_respond(&phy(), &memory(0.0, 7.0), 0.25);
        assert!((p - 0.5).abs() < 1e-12);
        assert_eq!(p_respond(&phy(), &memory(0.0, 0.0), 0.0), 0.0);
        assert!((p_respond(&phy(), &memory(0.0, 0.0), 1.0) - 0.6).abs() < 1e-12);
    }

    #[test]
    fn light_learning_adds_one() {
        let m = memory(3.0, 0.0);
        assert_eq!(
            learn_light(&m),
            Learned::LightExperience { p_exp_light: 4.0 }
        );
    }

    #[test]
    fn call_learning_rewards_and_unlearns_with_a_floor() {
        let m = memory(0.0, 5.0);
        assert_eq!(
            learn_call(&phy(), &m, true),
            Learned::CallExperience {
                fed: true,
                p_exp_call: 6.0
            }
        );
        assert_eq!(
            learn_call(&phy(), &m, false),
            Learned::CallExperience {
                fed: false,
                p_exp_call: 2.0
            }
        );
        let m = memory(0.0, 1.0);
        assert_eq!(
            learn_call(&phy(), &m, false),
            Learned::CallExperience {
                fed: false,
                p_exp_call: 0.0
            }
        );
    }

    #[test]
    fn eq9_by_hand_with_known_draws() {
        // a generator whose two draws we know
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (u1, u2) = (rng.random::<f64>(), rng.random::<f64>());
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let place = Place { ix: 1, iy: 1 };
        let first = visit_place(&phy(), &ConceptualMemory::void(), place, &mut rng);
        assert_eq!(
            first,
            Learned::PlaceVisited {
                place,
                visits: 1,
                gains: PlaceGains {
                    kp: 2.5 + 0.225 * u1,
                    kd: 0.5 + 0.2 * u2
                }
            }
        );
    }

    #[test]
    fn eq9_saturates() {
        let place = Place { ix: 0, iy: 0 };
        let mut m = ConceptualMemory::void();
        m.apply(&Learned::PlaceVisited {
            place,
            visits: 80,
            gains: PlaceGains { kp: 8.99, kd: 4.99 },
        });
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..10 {
            let l = visit_place(&phy(), &m, place, &mut rng);
            m.apply(&l);
        }
        assert_eq!(m.gains_at(&phy(), place), PlaceGains { kp: 9.0, kd: 5.0 });
        assert_eq!(m.visits(place), 90);
    }

    #[test]
    fn expected_gains_after_40_visits_are_the_papers() {
        // E[kp] = 2.5 + 40 * 0.225 / 2 = 7, E[kd] = 0.5 + 40 * 0.2 / 2 = 4.5 (docs/MODEL.md §4)
        let phy = phy();
        let place = Place { ix: 0, iy: 0 };
        let mut sum = (0.0, 0.0);
        let runs = 2000;
        for seed in 0..runs {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut m = ConceptualMemory::void();
            for _ in 0..40 {
                let l = visit_place(&phy, &m, place, &mut rng);
                m.apply(&l);
            }
            let g = m.gains_at(&phy, place);
            sum = (sum.0 + g.kp, sum.1 + g.kd);
        }
        let (kp, kd) = (sum.0 / runs as f64, sum.1 / runs as f64);
        assert!((kp - 7.0).abs() < 0.05, "{kp}");
        assert!((kd - 4.5).abs() < 0.05, "{kd}");
    }

    #[test]
    fn an_obstacle_is_remembered_once_per_place() {
        let place = Place { ix: 4, iy: 4 };
        let mut m = ConceptualMemory::void();
        let l = meet_obstacle(&m, place).unwrap();
        m.apply(&l);
        assert_eq!(meet_obstacle(&m, place), None);
    }

    proptest! {
        #[test]
        fn gains_never_exceed_saturation_and_never_fall(seed in any::<u64>(), visits in 1usize..200) {
            let phy = phy();
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let place = Place { ix: 0, iy: 0 };
            let mut m = ConceptualMemory::void();
            let mut last = m.gains_at(&phy, place);
            for _ in 0..visits {
                let l = visit_place(&phy, &m, place, &mut rng);
                m.apply(&l);
                let g = m.gains_at(&phy, place);
                prop_assert!(g.kp <= 9.0 && g.kd <= 5.0);
                prop_assert!(g.kp >= last.kp && g.kd >= last.kd);
                last = g;
            }
        }

        #[test]
        fn probabilities_stay_in_the_unit_interval(
            mood in 0.0f64..=1.0, light in 0.0f64..1e6, call in 0.0f64..1e6,
        ) {
            let phy = phy();
            let m = memory(light, call);
            let ps = p_search_light(&phy, &m, mood);
            let pr = p_respond(&phy, &m, mood);
            prop_assert!((0.0..=1.0).contains(&ps));
            prop_assert!((0.0..=1.0).contains(&pr));
        }

        #[test]
        fn experience_never_falls_below_its_floor(outcomes in proptest::collection::vec(any::<bool>(), 0..100)) {
            let phy = phy();
            let mut m = ConceptualMemory::void();
            for fed in outcomes {
                let l = learn_call(&phy, &m, fed);
                m.apply(&l);
                prop_assert!(m.p_exp_call() >= 0.0);
            }
        }
    }
}
