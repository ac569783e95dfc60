//! Tools over a CIRBA swarm: launching it as real processes, supervising them, and drawing
//! the paper's figures from the model.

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
pub mod chaos;
pub mod fault_bench;
pub mod faults;
pub mod figures;
pub mod floor;
pub mod launch;
pub mod paper;
pub mod plot;
pub mod profile;
pub mod rounds;
pub mod sim;
pub mod steal;
pub mod supervise;
