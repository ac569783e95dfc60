//! `swarm top`: a live view of a running swarm in the terminal. The view's state is
//! supervisor's [`TopModel`]; this file only takes samples, reads keys and draws.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Args;
use ipc_types::process::{monotonic_ns, pause};
use ipc_types::services::Receiver;
use ipc_types::{Namespace, running_swarms};
use ratatui::Frame;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Paragraph, Row, Table};
use supervisor::observer::Observer;
use supervisor::top::{SortBy, TopFrame, TopModel};

use ipc_types::messages::{
    ActuationFrame, GroupBroadcast, Heartbeat, Note, RoundReport, WorldStatus,
};

/// Arguments of `swarm top`.
#[derive(Args)]
pub struct TopArgs {
    /// The swarm id (default: the one swarm running on this host).
    #[arg(long)]
    swarm: Option<String>,
    /// Robots in the swarm (default: as many as its robots' lock files say).
    #[arg(long)]
    robots: Option<u16>,
    /// Milliseconds between redraws.
    #[arg(long, default_value_t = 250, value_name = "MS")]
    refresh_ms: u64,
}

/// Every subscription the view takes.
struct Feeds {
    status: Receiver<WorldStatus>,
    heartbeats: Receiver<Heartbeat>,
    broadcasts: Receiver<GroupBroadcast>,
    reports: Receiver<RoundReport>,
    notes: Receiver<Note>,
    actuations: Vec<Receiver<ActuationFrame>>,
}

impl Feeds {
    fn open(o: &Observer, robots: u16) -> anyhow::Result<Self> {
        Ok(Self {
            status: o.world_status()?,
            heartbeats: o.heartbeats()?,
            broadcasts: o.broadcasts()?,
            reports: o.round_reports()?,
            notes: o.notes_taken()?,
            actuations: (1..=robots)
                .map(|r| o.actuations(r))
                .collect::<Result<_, _>>()?,
        })
    }

    /// Everything waiting, into the model.
    fn take(&self, o: &Observer, top: &mut TopModel) {
        let now = monotonic_ns();
        for (s, from) in o.take_with_origin(&self.status) {
            top.on_status(&s, from, now);
        }
        for (h, from) in o.take_with_origin(&self.heartbeats) {
            top.on_heartbeat(&h, from, now);
        }
        for (b, from) in o.take_with_origin(&self.broadcasts) {
            top.on_broadcast(&b, from);
        }
        for (r, from) in o.take_with_origin(&self.reports) {
            top.on_report(&r, from, now);
        }
        for (n, _) in o.take_with_origin(&self.notes) {
            top.on_note(&n.text());
        }
        for rx in &self.actuations {
            for (a, from) in o.take_with_origin(rx) {
                top.on_actuation(&a, from);
            }
        }
    }
}

impl TopArgs {
    /// Shows the swarm until `q`, Esc, Ctrl-C or SIGTERM; the terminal is left as it was.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        let swarm = self.which_swarm()?;
        let ns = Namespace::new(&swarm)?;
        let robots = self.robots.unwrap_or_else(|| ns.robots_seen()).max(1);
        let observer = Observer::attach(&ns, "top", robots)?;
        let feeds = Feeds::open(&observer, robots)?;
        let mut terminal =
            ratatui::try_init().map_err(|e| anyhow::anyhow!("swarm top needs a terminal: {e}"))?;
        let shown = self.show(&swarm, &observer, &feeds, &mut terminal);
        ratatui::restore();
        shown?;
        Ok(ExitCode::SUCCESS)
    }

    fn which_swarm(&self) -> anyhow::Result<String> {
        if let Some(s) = &self.swarm {
            return Ok(s.clone());
        }
        match running_swarms().as_slice() {
            [one] => Ok(one.clone()),
            [] => anyhow::bail!("no swarm is running on this host (start one with swarm launch)"),
            many => anyhow::bail!(
                "{} swarms run on this host: {}; say which with --swarm",
                many.len(),
                many.join(", ")
            ),
        }
    }

    fn show(
        &self,
        swarm: &str,
        observer: &Observer,
        feeds: &Feeds,
        terminal: &mut ratatui::DefaultTerminal,
    ) -> anyhow::Result<()> {
        let mut top = TopModel::new();
        let (mut sort, mut paused) = (SortBy::default(), false);
        let refresh = Duration::from_millis(self.refresh_ms.max(20));
        let mut drawn: Option<Instant> = None;
        let mut shown = top.frame(monotonic_ns(), sort);
        while pause(observer.node(), Duration::from_millis(10)) {
            feeds.take(observer, &mut top);
            match key()? {
                Some(Key::Quit) => return Ok(()),
                Some(Key::Sort) => sort = sort.next(),
                Some(Key::Pause) => paused = !paused,
                None => {}
            }
            if drawn.is_none_or(|t| t.elapsed() >= refresh) {
                if !paused {
                    shown = top.frame(monotonic_ns(), sort);
                }
                terminal.draw(|f| draw(f, swarm, &shown, sort, paused))?;
                drawn = Some(Instant::now());
            }
        }
        Ok(())
    }
}

enum Key {
    Quit,
    Sort,
    Pause,
}

/// A key pressed, if one was.
fn key() -> std::io::Result<Option<Key>> {
    while event::poll(Duration::ZERO)? {
        let Event::Key(k) = event::read()? else {
            continue;
        };
        if k.kind != KeyEventKind::Press {
            continue;
        }
        let ctrl_c = k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL);
        return Ok(match k.code {
            _ if ctrl_c => Some(Key::Quit),
            KeyCode::Char('q') | KeyCode::Esc => Some(Key::Quit),
            KeyCode::Char('s') => Some(Key::Sort),
            KeyCode::Char('p') | KeyCode::Char(' ') => Some(Key::Pause),
            _ => None,
        });
    }
    Ok(None)
}

fn draw(f: &mut Frame, swarm: &str, shown: &TopFrame, sort: SortBy, paused: bool) {
    let [head, robots, hops, events, help] = Layout::vertical([
        Constraint::Length(shown.header.len() as u16 + 2),
        Constraint::Length(shown.robots.len() as u16 + 3),
        Constraint::Length(shown.hops.len() as u16 + 3),
        Constraint::Min(3),
        Constraint::Length(1),
    ])
    .areas(f.area());
    let title = format!(" swarm {swarm}{} ", if paused { " (paused)" } else { "" });
    let lines: Vec<Line> = shown
        .header
        .iter()
        .map(|l| Line::from(l.as_str()))
        .collect();
    f.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(title)),
        head,
    );
    f.render_widget(robot_table(shown, sort), robots);
    f.render_widget(hop_table(shown), hops);
    let keep = usize::from(events.height.saturating_sub(2));
    let recent = shown
        .events
        .iter()
        .skip(shown.events.len().saturating_sub(keep));
    let lines: Vec<Line> = recent.map(|e| Line::from(e.as_str())).collect();
    f.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(" events ")),
        events,
    );
    let keys = "q quit   s sort   p pause";
    f.render_widget(Paragraph::new(keys), help);
}

fn robot_table(shown: &TopFrame, sort: SortBy) -> Table<'static> {
    let header = [
        "robot", "status", "role", "doing", "hb ms", "pid", "inc", "mood", "kp", "kd", "P_exp_L",
        "P_exp_C", "light", "learned", "dropped",
    ];
    let rows = shown.robots.iter().map(|r| {
        Row::new(vec![
            format!("robot-{}", r.id),
            r.status.to_string(),
            r.role.to_string(),
            r.activity.to_string(),
            r.heartbeat_age_ms.to_string(),
            r.pid.to_string(),
            r.incarnation.to_string(),
            r.mood.map_or("-".into(), |m| format!("{m:.2}")),
            format!("{:.2}", r.kp),
            format!("{:.2}", r.kd),
            format!("{:.2}", r.p_exp_light),
            format!("{:.2}", r.p_exp_call),
            format!("{:.3}", r.light),
            r.learned.to_string(),
            r.dropped.to_string(),
        ])
    });
    let widths = [8, 7, 8, 10, 6, 8, 4, 5, 5, 5, 7, 7, 6, 7, 7].map(Constraint::Length);
    Table::new(rows, widths)
        .header(Row::new(header).style(Style::new().add_modifier(Modifier::BOLD)))
        .block(Block::bordered().title(format!(" robots (sorted by {}) ", sort.name())))
}

fn hop_table(shown: &TopFrame) -> Table<'static> {
    let header = ["leg", "p50 µs", "p90 µs", "p99 µs", "max µs", "rounds"];
    let rows = shown.hops.iter().map(|h| {
        Row::new(vec![
            h.leg.clone(),
            format!("{:.0}", h.us.p50),
            format!("{:.0}", h.us.p90),
            format!("{:.0}", h.us.p99),
            format!("{:.0}", h.us.max),
            h.us.count.to_string(),
        ])
    });
    let widths = [20, 9, 9, 9, 9, 8].map(Constraint::Length);
    Table::new(rows, widths)
        .header(Row::new(header).style(Style::new().add_modifier(Modifier::BOLD)))
        .block(Block::bordered().title(" latency, last 1000 rounds "))
}
