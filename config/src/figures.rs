//! The paper's figures: what each draws.

use serde::{Deserialize, Serialize};

use crate::validate::{count, finite, invalid, positive, unit_closed};
use crate::{ConfigError, MAX_ROBOTS};

/// How the paper's figures are drawn from the model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FigureParams {
    /// Fig. 2: number of decisions of one robot.
    pub trials: u32,
    /// Fig. 2: chance that a goal-directed search finds light.
    pub p_find_seeking: f64,
    /// Fig. 2: chance that a random walk finds light.
    pub p_find_wandering: f64,
    /// Fig. 3: number of visits to one place.
    pub visits: u32,
    /// Fig. 3: robots whose gains make the group's.
    pub robots: u16,
    /// Fig. 4: the visits whose gains drive the heading responses.
    pub response_visits: Vec<u32>,
    /// Fig. 4: initial heading.
    pub theta0: f64,
    /// Fig. 4: reference heading.
    pub theta_ref: f64,
    /// Fig. 4: simulated seconds of each response.
    pub response_duration: f64,
}

impl FigureParams {
    /// Checks the rules of this section; the first broken one is returned.
    pub(crate) fn check(&self) -> Result<(), ConfigError> {
        let fig = self;
        count("figures.trials", u64::from(fig.trials), 1, 1_000_000)?;
        unit_closed("figures.p_find_seeking", fig.p_find_seeking)?;
        unit_closed("figures.p_find_wandering", fig.p_find_wandering)?;
        count("figures.visits", u64::from(fig.visits), 1, 1_000_000)?;
        count(
            "figures.robots",
            u64::from(fig.robots),
            1,
            u64::from(MAX_ROBOTS),
        )?;
        let v = &fig.response_visits;
        if v.is_empty()
            || v.windows(2).any(|w| w[0] >= w[1])
            || v[0] == 0
            || v.iter().any(|&x| x > fig.visits)
        {
            let rule = format!(
                "must be visits in strictly increasing order within 1..={}",
                fig.visits
            );
            return Err(invalid("figures.response_visits", format!("{v:?}"), rule));
        }
        for (field, theta) in [
            ("figures.theta0", fig.theta0),
            ("figures.theta_ref", fig.theta_ref),
        ] {
            finite(field, theta)?;
            if theta.abs() > std::f64::consts::TAU {
                return Err(invalid(
                    field,
                    theta,
                    "must be a heading within one turn, |theta| <= 2 pi",
                ));
            }
        }
        positive("figures.response_duration", fig.response_duration, 1e5)
    }
}
