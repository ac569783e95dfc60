//! `swarm hz SERVICE`: the rate of one service of a running swarm, window by window.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Args;
use ipc_types::process::pause;

use super::TapArgs;

/// Arguments of `swarm hz`.
#[derive(Args)]
pub struct HzArgs {
    #[command(flatten)]
    tap: TapArgs,
    /// Seconds each line's rate is measured over.
    #[arg(long, default_value_t = 1.0, value_name = "SECONDS")]
    window: f64,
    /// Stop after this many seconds (default: at Ctrl-C).
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
}

impl HzArgs {
    /// Prints a line per window: the rate, the gaps between samples, and how many came from
    /// a process that holds no identity of the swarm.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        if !(self.window.is_finite() && self.window > 0.0) {
            anyhow::bail!(
                "--window must be a positive number of seconds, not {}",
                self.window
            );
        }
        let (service, mut tap) = self.tap.attach("hz")?;
        let name = service.name();
        let began = Instant::now();
        let window = Duration::from_secs_f64(self.window);
        let mut taken = Vec::new();
        let mut gaps_ns: Vec<u64> = Vec::new();
        let (mut samples, mut strangers, mut last_ns) = (0u64, 0u64, None::<u64>);
        let mut window_start = Instant::now();
        while pause(tap.node(), Duration::from_millis(2)) {
            taken.clear();
            tap.take(&mut taken, false);
            for t in &taken {
                samples += 1;
                strangers += u64::from(t.stranger);
                if let Some(l) = last_ns {
                    gaps_ns.push(t.taken_ns.saturating_sub(l));
                }
                last_ns = Some(t.taken_ns);
            }
            if window_start.elapsed() >= window {
                say_window(&name, samples, strangers, &gaps_ns, window_start.elapsed());
                (samples, strangers) = (0, 0);
                gaps_ns.clear();
                window_start = Instant::now();
            }
            if self
                .duration
                .is_some_and(|d| began.elapsed().as_secs_f64() >= d)
            {
                break;
            }
        }
        Ok(ExitCode::SUCCESS)
    }
}

/// One line: the window's rate and gaps.
fn say_window(name: &str, samples: u64, strangers: u64, gaps_ns: &[u64], over: Duration) {
    let rate = samples as f64 / over.as_secs_f64();
    let mut line = format!(
        "{name}: {rate:.1} Hz ({samples} samples in {:.2} s)",
        over.as_secs_f64()
    );
    if !gaps_ns.is_empty() {
        let ms = |ns: u64| ns as f64 / 1e6;
        let mean = gaps_ns.iter().sum::<u64>() as f64 / gaps_ns.len() as f64 / 1e6;
        let (min, max) = (
            gaps_ns.iter().min().copied().unwrap_or(0),
            gaps_ns.iter().max().copied().unwrap_or(0),
        );
        line.push_str(&format!(
            ", gaps min {:.3} / mean {mean:.3} / max {:.3} ms",
            ms(min),
            ms(max)
        ));
    }
    if strangers > 0 {
        line.push_str(&format!(
            ", {strangers} from a process that holds no identity of the swarm"
        ));
    }
    println!("{line}");
}
