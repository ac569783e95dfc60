//! Measurements of a CIRBA swarm on its real processes.
//!
//! - [`profile`]: `swarm profile-latency`, the latency of group decisions hop by hop;
//! - [`floor`]: the bare iceoryx2 relay of the same topology, the floor the profile compares
//!   against;
//! - [`fault_bench`]: `swarm fault-bench`, how fast the swarm finds and recovers from kills
//!   and stops;
//! - [`steal`]: the hypervisor's steal time while a measurement runs.

pub mod fault_bench;
pub mod floor;
pub mod profile;
pub mod steal;
