//! The gateway of one host of a swarm that spans hosts.
//!
//! Inside a host the swarm's processes meet in iceoryx2 shared memory, as on one machine.
//! Between hosts only the gateways meet, over Zenoh: each carries out what a peer on another
//! host needs (sensor frames and actuations of remote robots, relay hops, broadcasts,
//! heartbeats, round reports, notes) and publishes in its own host's shared memory what comes
//! in, standing in for the remote identities, so that no robot and no world knows whether a
//! peer is local or remote.
//!
//! - [`routes`]: what crosses and who may send it, without I/O;
//! - [`trust`]: who may join: mutual TLS with the swarm's credentials, access by host name;
//! - [`refusals`]: the peers Zenoh turned away, taken from its log;
//! - [`bridge`]: the process: its ports, its Zenoh session and its loop.

pub mod bridge;
pub mod refusals;
pub mod routes;
pub mod trust;
