//! `swarm echo SERVICE`: every sample of one service of a running swarm, as JSON lines.

use std::io::Write as _;
use std::process::ExitCode;
use std::time::Duration;

use clap::Args;
use ipc_types::process::pause;

use super::TapArgs;

/// Arguments of `swarm echo`.
#[derive(Args)]
pub struct EchoArgs {
    #[command(flatten)]
    tap: TapArgs,
    /// Stop after this many samples.
    #[arg(long, value_name = "N")]
    count: Option<u64>,
}

impl EchoArgs {
    /// Prints the service's samples until Ctrl-C, `--count`, or stdout closes.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        let (service, mut tap) = self.tap.attach("echo")?;
        let name = serde_json::Value::String(service.name()).to_string();
        let mut taken = Vec::new();
        let mut printed = 0u64;
        let mut out = std::io::stdout().lock();
        while pause(tap.node(), Duration::from_millis(5)) {
            taken.clear();
            tap.take(&mut taken, true);
            for t in &taken {
                let from = serde_json::Value::String(t.from.to_string()).to_string();
                let message = t.json.as_deref().unwrap_or("null");
                let line = format!(
                    "{{\"service\":{name},\"from\":{from},\"taken_ns\":{},\"message\":{message}}}",
                    t.taken_ns
                );
                // a reader that went away (`| head`) ends the echo, quietly
                if writeln!(out, "{line}").and_then(|()| out.flush()).is_err() {
                    return Ok(ExitCode::SUCCESS);
                }
                printed += 1;
                if self.count.is_some_and(|n| printed >= n) {
                    return Ok(ExitCode::SUCCESS);
                }
            }
        }
        Ok(ExitCode::SUCCESS)
    }
}
