//! Launching a CIRBA swarm as real processes and reading what it did.
//!
//! - [`supervise`]: starting the world and the robots, restarting robots with their memory,
//!   ending them and removing what they leave behind;
//! - [`launch`]: `swarm launch`, a whole run with its progress, summary and run directory;
//! - [`faults`]: plans of kills and stops carried out against a running swarm;
//! - [`observer`]: watching a swarm from outside, taking each sample only from its sender;
//! - [`run_dir`]: the files of a run's directory, named once;
//! - [`rounds`] and [`analysis`]: decision rounds as their members report them, and what a
//!   recording says about the formation.

/// Prints a line on stdout, and gives up quietly when the reader has gone (`swarm ... | head`):
/// a closed pipe is not an error of the swarm's.
#[macro_export]
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

pub mod analysis;
pub mod faults;
pub mod launch;
pub mod observer;
pub mod rounds;
pub mod run_dir;
pub mod supervise;
pub mod tap;
pub mod top;
