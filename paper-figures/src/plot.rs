//! Line charts written as PNG and SVG, with a font kept in the repository so that they render
//! on a machine without any system fonts.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

/// DejaVu Sans (Bitstream Vera licence, see `assets/fonts/DejaVuSans-LICENSE.txt`).
const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

/// Colours of series 0, 1, 2, ...; the last ones are reserved for "group" and references.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
    RGBColor(188, 189, 34),
];

/// Why a plot could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The bundled font did not load.
    #[error("the bundled font did not load")]
    Font,
    /// Drawing or writing the file failed.
    #[error("cannot draw {path}: {message}")]
    Draw {
        /// The file being written.
        path: PathBuf,
        /// What the backend said.
        message: String,
    },
}

fn register_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED
        .get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok { Ok(()) } else { Err(PlotError::Font) }
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stroke {
    /// A solid line.
    Solid,
    /// A thick solid line, for the series that matters most.
    Bold,
    /// A dashed line, for references.
    Dashed,
}

/// One line of a panel.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// The points.
    pub points: Vec<(f64, f64)>,
    /// Its colour.
    pub color: RGBColor,
    /// Its stroke.
    pub stroke: Stroke,
}

/// One set of axes.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Caption above the axes.
    pub caption: String,
    /// Label of the x axis.
    pub x_label: String,
    /// Label of the y axis.
    pub y_label: String,
    /// Range of x.
    pub x_range: Range<f64>,
    /// Range of y.
    pub y_range: Range<f64>,
    /// The lines.
    pub series: Vec<Series>,
}

/// Writes `panels` side by side under `title` as `<stem>.png` and `<stem>.svg`.
pub fn write_figure(
    stem: &Path,
    title: &str,
    panels: &[Panel],
    size: (u32, u32),
) -> Result<Vec<PathBuf>, PlotError> {
    register_font()?;
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let fail = |path: &Path| {
        let path = path.to_path_buf();
        move |message: String| PlotError::Draw { path, message }
    };
    render(
        BitMapBackend::new(&png, size).into_drawing_area(),
        title,
        panels,
    )
    .map_err(fail(&png))?;
    render(
        SVGBackend::new(&svg, size).into_drawing_area(),
        title,
        panels,
    )
    .map_err(fail(&svg))?;
    Ok(vec![png, svg])
}

/// An axis tick: whole numbers without a decimal point, others to three decimals at most.
fn tick_label(v: &f64) -> String {
    format!("{}", (v * 1000.0).round() / 1000.0)
}

fn render<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    panels: &[Panel],
) -> Result<(), String> {
    let e = |err: DrawingAreaErrorKind<DB::ErrorType>| err.to_string();
    root.fill(&WHITE).map_err(e)?;
    let body = root.titled(title, (FAMILY, 22)).map_err(e)?;
    let areas = body.split_evenly((1, panels.len().max(1)));
    for (area, panel) in areas.iter().zip(panels) {
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.caption, (FAMILY, 18))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(56)
            .build_cartesian_2d(panel.x_range.clone(), panel.y_range.clone())
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(panel.x_label.as_str())
            .y_desc(panel.y_label.as_str())
            .x_label_formatter(&tick_label)
            .y_label_formatter(&tick_label)
            .label_style((FAMILY, 14))
            .axis_desc_style((FAMILY, 16))
            .draw()
            .map_err(e)?;
        for s in &panel.series {
            let color = s.color;
            let width = if s.stroke == Stroke::Bold { 3 } else { 1 };
            let style = ShapeStyle::from(&color).stroke_width(width);
            let drawn = match s.stroke {
                Stroke::Dashed => chart
                    .draw_series(DashedLineSeries::new(s.points.iter().copied(), 6, 4, style))
                    .map_err(e)?,
                Stroke::Solid | Stroke::Bold => chart
                    .draw_series(LineSeries::new(s.points.iter().copied(), style))
                    .map_err(e)?,
            };
            drawn.label(s.label.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(width))
            });
        }
        chart
            .configure_series_labels()
            .label_font((FAMILY, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// Points of a circle, for shapes in data coordinates.
fn circle_points(x: f64, y: f64, r: f64) -> Vec<(f64, f64)> {
    (0..=48)
        .map(|i| {
            let a = std::f64::consts::TAU * f64::from(i) / 48.0;
            (x + r * a.cos(), y + r * a.sin())
        })
        .collect()
}

/// The arena's chart in the trajectory picture.
type ArenaChart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// What drawing on a bitmap can fail with.
type BitmapError = DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>;

/// Writes `path` (PNG): the arena of `config` with its obstacles, lights (and the ring inside
/// which the light feeds), home, and each robot's path from start (circle) to end (cross).
pub fn write_trajectory(
    path: &Path,
    config: &swarm_config::SwarmConfig,
    paths: &[(u16, Vec<(f64, f64)>)],
) -> Result<(), PlotError> {
    register_font()?;
    let (w, h) = (config.arena.width, config.arena.height);
    let side = 860u32;
    let size = (
        side,
        (f64::from(side) * (h / w)).round().clamp(300.0, 2000.0) as u32 + 40,
    );
    let root = BitMapBackend::new(path, size).into_drawing_area();
    let draw = || -> Result<(), BitmapError> {
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "{} robots, seed {}: paths over {} simulated s",
                    config.swarm.robots, config.swarm.seed, config.swarm.duration
                ),
                (FAMILY, 20),
            )
            .margin(16)
            .x_label_area_size(40)
            .y_label_area_size(48)
            .build_cartesian_2d(0.0..w, 0.0..h)?;
        chart
            .configure_mesh()
            .x_desc("x (m)")
            .y_desc("y (m)")
            .x_label_formatter(&tick_label)
            .y_label_formatter(&tick_label)
            .label_style((FAMILY, 14))
            .axis_desc_style((FAMILY, 16))
            .draw()?;
        draw_obstacles(&mut chart, &config.obstacles)?;
        draw_lights(&mut chart, config)?;
        draw_home(&mut chart, &config.home)?;
        draw_paths(&mut chart, paths)?;
        chart
            .configure_series_labels()
            .label_font((FAMILY, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperLeft)
            .draw()?;
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| PlotError::Draw {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

fn draw_obstacles(
    chart: &mut ArenaChart<'_, '_>,
    obstacles: &[swarm_config::Obstacle],
) -> Result<(), BitmapError> {
    let grey = RGBColor(150, 150, 150);
    for o in obstacles {
        let outline = match *o {
            swarm_config::Obstacle::Circle { x, y, radius } => circle_points(x, y, radius),
            swarm_config::Obstacle::Box {
                x,
                y,
                width,
                height,
            } => {
                let (hx, hy) = (width / 2.0, height / 2.0);
                vec![
                    (x - hx, y - hy),
                    (x + hx, y - hy),
                    (x + hx, y + hy),
                    (x - hx, y + hy),
                ]
            }
        };
        chart.draw_series(std::iter::once(Polygon::new(outline, grey.filled())))?;
    }
    Ok(())
}

/// Each light, shaded where its reading exceeds `L_h` (where it feeds).
fn draw_lights(
    chart: &mut ArenaChart<'_, '_>,
    config: &swarm_config::SwarmConfig,
) -> Result<(), BitmapError> {
    let amber = RGBColor(230, 170, 0);
    for l in &config.lights {
        // the reading exceeds L_h inside d = d0 * sqrt(I / L_h - 1)
        let ratio = l.intensity / config.senses.happiness_threshold - 1.0;
        if ratio > 0.0 {
            chart.draw_series(std::iter::once(Polygon::new(
                circle_points(l.x, l.y, l.d0 * ratio.sqrt()),
                amber.mix(0.25).filled(),
            )))?;
        }
        chart.draw_series(std::iter::once(Circle::new((l.x, l.y), 9, amber.filled())))?;
    }
    Ok(())
}

fn draw_home(
    chart: &mut ArenaChart<'_, '_>,
    home: &swarm_config::HomeBase,
) -> Result<(), BitmapError> {
    let green = RGBColor(20, 90, 40);
    chart.draw_series(std::iter::once(Polygon::new(
        circle_points(home.x, home.y, home.radius),
        green.mix(0.12).filled(),
    )))?;
    chart.draw_series(std::iter::once(PathElement::new(
        circle_points(home.x, home.y, home.radius),
        BLACK.stroke_width(1),
    )))?;
    chart.draw_series(std::iter::once(Text::new(
        "home",
        (home.x + home.radius * 0.8, home.y + home.radius * 0.8),
        (FAMILY, 14).into_font().color(&green),
    )))?;
    Ok(())
}

/// Each robot's path, from its start (a dot) to its end (a cross), with a legend entry.
fn draw_paths(
    chart: &mut ArenaChart<'_, '_>,
    paths: &[(u16, Vec<(f64, f64)>)],
) -> Result<(), BitmapError> {
    for (i, (id, points)) in paths.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(
                points.iter().copied(),
                color.stroke_width(2),
            ))?
            .label(format!("robot {id}"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        if let (Some(&start), Some(&end)) = (points.first(), points.last()) {
            chart.draw_series(std::iter::once(Circle::new(start, 5, color.filled())))?;
            chart.draw_series(std::iter::once(Cross::new(end, 7, color.stroke_width(3))))?;
        }
    }
    Ok(())
}
