//! Writes the paper's Figures 2, 3 and 4: PNG, SVG and CSV each, and a summary of their key
//! numbers.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::figures::{
    FigureData, GainPoint, HeadingResponse, ProbabilityTrial, gains_at, step_fluctuation,
};
use crate::plot::{PALETTE, Panel, PlotError, Series, Stroke, write_figure};

/// Why the figures could not be written.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// The output directory or a data file could not be written.
    #[error("cannot write {path}: {cause}")]
    Write {
        /// The file or directory.
        path: PathBuf,
        /// What the OS said.
        cause: std::io::Error,
    },
    /// A plot failed.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// The configuration and recording of the run in `dir` (a launch's run directory); the
/// configuration is the one in the recording's header, which every process loaded.
pub fn read_run(
    dir: &Path,
) -> anyhow::Result<(
    swarm_config::SwarmConfig,
    Vec<world_engine::recording::Record>,
)> {
    use anyhow::Context as _;
    let path = dir.join("recording.bin");
    let records = world_engine::recording::read_recording(&path)?;
    let Some(world_engine::recording::Record::Header { config_toml, .. }) = records.first() else {
        anyhow::bail!("{} has no header", path.display());
    };
    let config = swarm_config::SwarmConfig::from_toml(config_toml, &path.display().to_string())
        .with_context(|| format!("the configuration in {}", path.display()))?;
    Ok((config, records))
}

/// Key numbers of the three figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FigureSummary {
    /// The seed.
    pub seed: u64,
    /// Fig. 2: mean `P_sl` over the first 10 trials.
    pub p_sl_first10: f64,
    /// Fig. 2: mean `P_rsp` over the first 10 trials.
    pub p_rsp_first10: f64,
    /// Fig. 2: first trial with `P_sl = 1`.
    pub p_sl_first_one: Option<u32>,
    /// Fig. 2: first trial with `P_rsp = 1`.
    pub p_rsp_first_one: Option<u32>,
    /// Fig. 2: trials below 1 after `P_rsp` first reached 1.
    pub p_rsp_dips: usize,
    /// Fig. 3: `(series, kp, kd)` after 40 visits (or the last visit).
    pub gains_after_40: Vec<(String, f64, f64)>,
    /// Fig. 3: `(series, std of kp steps, std of kd steps)` over visits 1..=40.
    pub fluctuation: Vec<(String, f64, f64)>,
    /// Fig. 4: `(visit, kp, kd, 2% settling time s, overshoot)`.
    pub responses: Vec<(u32, f64, f64, Option<f64>, f64)>,
}

impl FigureSummary {
    /// The summary of `data`.
    pub fn of(data: &FigureData) -> Self {
        let p = &data.probability;
        let mean10 = |f: fn(&ProbabilityTrial) -> f64| {
            let n = p.len().clamp(1, 10) as f64;
            p.iter().take(10).map(f).sum::<f64>() / n
        };
        let first_one =
            |f: fn(&ProbabilityTrial) -> f64| p.iter().find(|t| f(t) >= 1.0).map(|t| t.trial);
        let p_rsp_first_one = first_one(|t| t.p_rsp);
        let p_rsp_dips = p_rsp_first_one.map_or(0, |first| {
            p.iter()
                .filter(|t| t.trial > first && t.p_rsp < 1.0)
                .count()
        });
        let last_visit = data.gains.iter().map(|g| g.visit).max().unwrap_or(0);
        let at = 40.min(last_visit);
        let names = series_names(&data.gains);
        Self {
            seed: data.seed,
            p_sl_first10: mean10(|t| t.p_sl),
            p_rsp_first10: mean10(|t| t.p_rsp),
            p_sl_first_one: first_one(|t| t.p_sl),
            p_rsp_first_one,
            p_rsp_dips,
            gains_after_40: names
                .iter()
                .filter_map(|s| gains_at(&data.gains, s, at).map(|g| (s.clone(), g.kp, g.kd)))
                .collect(),
            fluctuation: names
                .iter()
                .map(|s| {
                    (
                        s.clone(),
                        step_fluctuation(&data.gains, s, at, false),
                        step_fluctuation(&data.gains, s, at, true),
                    )
                })
                .collect(),
            responses: data
                .responses
                .iter()
                .map(|r| {
                    (
                        r.visit,
                        r.gains.kp,
                        r.gains.kd,
                        r.settling_time,
                        r.overshoot,
                    )
                })
                .collect(),
        }
    }
}

/// The series of Fig. 3's data, in order of first appearance.
fn series_names(points: &[GainPoint]) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for p in points {
        if !names.contains(&p.series) {
            names.push(p.series.clone());
        }
    }
    names
}

fn write(path: &Path, text: &str) -> Result<(), FigureError> {
    std::fs::write(path, text).map_err(|cause| FigureError::Write {
        path: path.to_path_buf(),
        cause,
    })
}

/// Writes the three figures of `data` into `dir` with names prefixed by `prefix` (empty for the
/// model, `run_` for a recorded run); returns every file written.
pub fn write_figures(
    data: &FigureData,
    dir: &Path,
    prefix: &str,
    source: &str,
) -> Result<Vec<PathBuf>, FigureError> {
    std::fs::create_dir_all(dir).map_err(|cause| FigureError::Write {
        path: dir.to_path_buf(),
        cause,
    })?;
    let mut files = Vec::new();
    let mut csv = |name: &str, text: String| -> Result<(), FigureError> {
        let path = dir.join(format!("{prefix}{name}.csv"));
        write(&path, &text)?;
        files.push(path);
        Ok(())
    };
    if !data.probability.is_empty() {
        csv("fig2_probability", data.fig2_csv())?;
    }
    csv("fig3_gains", data.fig3_csv())?;
    csv("fig4_heading", data.fig4_csv())?;

    if !data.probability.is_empty() {
        files.extend(write_figure(
            &dir.join(format!("{prefix}fig2_probability")),
            &format!(
                "Fig. 2: probability of searching light (eq. 3) and of responding to call (eq. 4), {source}"
            ),
            &probability_panels(&data.probability),
            (1400, 560),
        )?);
    }
    files.extend(write_figure(
        &dir.join(format!("{prefix}fig3_gains")),
        &format!(
            "Fig. 3: variation of kp and kd w.r.t. number of visits (eq. 9a, 9b, 14), {source}"
        ),
        &gain_panels(&data.gains),
        (1400, 560),
    )?);
    files.extend(write_figure(
        &dir.join(format!("{prefix}fig4_heading")),
        &format!("Fig. 4: response of CIRBA after different visits (eq. 8a), {source}"),
        &[response_panel(&data.responses)],
        (900, 620),
    )?);
    let summary = dir.join(format!("{prefix}figures.json"));
    let json = serde_json::to_string_pretty(&FigureSummary::of(data)).unwrap_or_default();
    write(&summary, &json)?;
    files.push(summary);
    Ok(files)
}

fn probability_panels(trials: &[ProbabilityTrial]) -> Vec<Panel> {
    let n = trials.len() as f64;
    let panel = |caption: &str, y: &str, f: fn(&ProbabilityTrial) -> f64, color| Panel {
        caption: caption.to_string(),
        x_label: "trial".to_string(),
        y_label: y.to_string(),
        x_range: 0.0..n + 1.0,
        y_range: 0.0..1.05,
        series: vec![Series {
            label: y.to_string(),
            points: trials.iter().map(|t| (f64::from(t.trial), f(t))).collect(),
            color,
            stroke: Stroke::Solid,
        }],
    };
    vec![
        panel("(a) searching light, eq. 3", "P_sl", |t| t.p_sl, PALETTE[0]),
        panel(
            "(b) responding to a home call, eq. 4",
            "P_rsp",
            |t| t.p_rsp,
            PALETTE[1],
        ),
    ]
}

fn gain_panels(points: &[GainPoint]) -> Vec<Panel> {
    let names = series_names(points);
    let visits = points.iter().map(|p| p.visit).max().unwrap_or(1) as f64;
    let series = |kd: bool| -> Vec<Series> {
        names
            .iter()
            .enumerate()
            .map(|(i, name)| {
                let group = name == "group";
                Series {
                    label: name.clone(),
                    points: points
                        .iter()
                        .filter(|p| &p.series == name)
                        .map(|p| (f64::from(p.visit), if kd { p.kd } else { p.kp }))
                        .collect(),
                    color: if group { RGB_BLACK } else { PALETTE[i % 6] },
                    stroke: if group { Stroke::Bold } else { Stroke::Solid },
                }
            })
            .collect()
    };
    let top = |kd: bool| {
        points
            .iter()
            .map(|p| if kd { p.kd } else { p.kp })
            .fold(0.0, f64::max)
            * 1.08
    };
    vec![
        Panel {
            caption: "(a) proportional gain kp".to_string(),
            x_label: "visits to the place".to_string(),
            y_label: "kp".to_string(),
            x_range: 0.0..visits,
            y_range: 0.0..top(false),
            series: series(false),
        },
        Panel {
            caption: "(b) derivative gain kd".to_string(),
            x_label: "visits to the place".to_string(),
            y_label: "kd".to_string(),
            x_range: 0.0..visits,
            y_range: 0.0..top(true),
            series: series(true),
        },
    ]
}

const RGB_BLACK: plotters::style::RGBColor = plotters::style::RGBColor(0, 0, 0);

fn response_panel(responses: &[HeadingResponse]) -> Panel {
    let duration = responses
        .iter()
        .filter_map(|r| r.samples.last().map(|s| s.0))
        .fold(1.0, f64::max);
    let top = responses
        .iter()
        .flat_map(|r| r.samples.iter().map(|s| s.1))
        .fold(1.0, f64::max)
        * 1.1;
    let mut series: Vec<Series> = responses
        .iter()
        .enumerate()
        .map(|(i, r)| Series {
            label: match r.settling_time {
                Some(ts) => format!(
                    "visit {} (kp {:.2}, kd {:.2}, 2% settling {:.2} s)",
                    r.visit, r.gains.kp, r.gains.kd, ts
                ),
                None => format!("visit {} (not settled)", r.visit),
            },
            points: r.samples.clone(),
            color: PALETTE[i % PALETTE.len()],
            stroke: Stroke::Solid,
        })
        .collect();
    if let Some(r) = responses.first() {
        series.push(Series {
            label: "theta_ref".to_string(),
            points: vec![(0.0, r.theta_ref), (duration, r.theta_ref)],
            color: RGB_BLACK,
            stroke: Stroke::Dashed,
        });
    }
    Panel {
        caption: "lead robot, theta_0 = 0.04 rad".to_string(),
        x_label: "time (s)".to_string(),
        y_label: "heading theta (rad)".to_string(),
        x_range: 0.0..duration,
        y_range: 0.0..top,
        series,
    }
}

/// One line on stdout; a reader that has gone (`swarm figures | head`) is not an error.
fn say(line: std::fmt::Arguments<'_>) {
    use std::io::Write as _;
    let _ = writeln!(std::io::stdout(), "{line}");
}

/// Prints the figures' key numbers.
pub fn print_figure_summary(s: &FigureSummary) {
    let opt = |v: Option<u32>| v.map_or("never".to_string(), |v| v.to_string());
    say(format_args!("Figures, seed {}", s.seed));
    if s.p_sl_first_one.is_some() || s.p_sl_first10 > 0.0 {
        say(format_args!(
            "Fig. 2  first 10 trials: mean P_sl {:.3}, mean P_rsp {:.3}; P_sl first 1 at trial {}, P_rsp at trial {}; {} dips of P_rsp after",
            s.p_sl_first10,
            s.p_rsp_first10,
            opt(s.p_sl_first_one),
            opt(s.p_rsp_first_one),
            s.p_rsp_dips
        ));
    }
    say(format_args!(
        "Fig. 3  after 40 visits (kp, kd) and step std (kp, kd):"
    ));
    for ((name, kp, kd), (_, fkp, fkd)) in s.gains_after_40.iter().zip(&s.fluctuation) {
        say(format_args!(
            "          {name:<7} {kp:5.2} {kd:5.2}   {fkp:.4} {fkd:.4}"
        ));
    }
    say(format_args!(
        "Fig. 4  visit  kp     kd     2% settling  overshoot"
    ));
    for (visit, kp, kd, ts, os) in &s.responses {
        let ts = ts.map_or("not settled".to_string(), |t| format!("{t:.2} s"));
        say(format_args!(
            "        {visit:5}  {kp:5.2}  {kd:5.2}  {ts:>11}  {:8.1}%",
            os * 100.0
        ));
    }
}

/// `swarm figures`: the model's figures for `seed` (default: the configuration's) into `out`,
/// and with `from_run`, Figs. 3 and 4 from that run's recording beside them.
pub fn figures_command(
    seed: Option<u64>,
    out: Option<std::path::PathBuf>,
    config: Option<std::path::PathBuf>,
    from_run: Option<std::path::PathBuf>,
) -> anyhow::Result<()> {
    use anyhow::Context as _;
    let run = match &from_run {
        Some(dir) => Some(read_run(dir)?),
        None => None,
    };
    let config = match (&run, config) {
        (Some((run_config, _)), None) => run_config.clone(),
        (_, path) => swarm_config::SwarmConfig::load_or_default(path.as_deref())?,
    };
    let out = out.unwrap_or_else(|| match &from_run {
        Some(dir) => dir.join("figures"),
        None => std::path::PathBuf::from("figures"),
    });
    let seed = seed.unwrap_or(config.swarm.seed);
    let data = FigureData::from_model(&config, seed).context("drawing the figures' data")?;
    let mut files = write_figures(&data, &out, "", "from the model")?;
    print_figure_summary(&FigureSummary::of(&data));
    if let (Some((_, records)), Some(dir)) = (&run, &from_run) {
        let (run_data, at) = FigureData::from_run(&config, records)
            .with_context(|| format!("drawing the figures of {}", dir.display()))?;
        let (place, visits) = (at.place, at.visits);
        let source = format!("run {} (place {place:?}, {visits} visits)", dir.display());
        files.extend(write_figures(&run_data, &out, "run_", &source)?);
        say(format_args!(
            "\nFrom the run, at the place every robot visited most, {place:?} ({visits} visits each):"
        ));
        if !at.missing.is_empty() {
            say(format_args!(
                "  the robots made {visits} visits there, so Fig. 4 leaves out visits {:?} of figures.response_visits (a longer run reaches them)",
                at.missing
            ));
        }
        print_figure_summary(&FigureSummary::of(&run_data));
    }
    say(format_args!("\nwritten:"));
    for f in files {
        say(format_args!("  {}", f.display()));
    }
    Ok(())
}
