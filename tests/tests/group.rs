//! The group protocol over real processes: the relay, the pivot's broadcast, group decisions.

use std::time::Duration;

use swarm_tests::TestSwarm;
use swarm_tools::sim::simulate_to_file;

#[test]
fn processes_give_the_simulations_recording_byte_for_byte() -> anyhow::Result<()> {
    let overlay = "[swarm]\nduration = 20.0\nseed = 5\nanswer_deadline_ms = 20000\n[formation]\nrelay_timeout_ms = 20000\n";
    let mut swarm = TestSwarm::start("equiv", overlay)?;
    swarm.wait_world(Duration::from_secs(120))?;
    let processes = swarm.recording_bytes()?;
    let simulated = swarm.dir().join("simulated.bin");
    simulate_to_file(swarm.config(), &simulated)?;
    let simulation = std::fs::read(&simulated)?;
    swarm.finish(Duration::from_secs(2))?;
    assert_eq!(
        processes.len(),
        simulation.len(),
        "recordings differ in length"
    );
    assert!(processes == simulation, "the recordings differ");
    Ok(())
}
