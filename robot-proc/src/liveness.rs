//! Which robots' nodes are alive, as iceoryx2 lists them, and a listing off the robot's loop.
//!
//! Listing a namespace's nodes opens and reads a few files per node: 0.5 to 1.2 ms on the
//! 2-vCPU machines here, longer than a 1 kHz tick, so a robot that listed in its loop every
//! 500 ms let that tick's round be overtaken by the next frames. A robot lists in its loop only
//! when told of a death (iceoryx2's "peer gone"), where the answer is urgent; the periodic
//! listing, which catches what nobody told, runs in a thread under `SCHED_IDLE`, on CPU time
//! nobody else wants.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use formation::MemberSet;
use ipc_types::live_robots;
use ipc_types::process::{SchedPolicy, monotonic_ns, set_sched_policy};
use ipc_types::{IpcError, Namespace};
use tracing::debug;

/// The robots of `ns` whose nodes are alive.
pub fn alive_robots(ns: &Namespace) -> Result<MemberSet, IpcError> {
    Ok(MemberSet::of_numbers(live_robots(&ns.nodes()?)))
}

/// A listing's outcome: when it began (CLOCK_MONOTONIC ns) and the robots alive.
pub type Listing = (u64, MemberSet);

#[derive(Default)]
struct Shared {
    /// The newest listing not yet taken.
    newest: Mutex<Option<Listing>>,
    /// When the latest listing, the robot's own or the thread's, began (CLOCK_MONOTONIC ns).
    latest_ns: AtomicU64,
    /// When the robot's own latest listing began; 0 before its first.
    own_ns: AtomicU64,
    /// Set when the listing should end.
    stop: Mutex<bool>,
    /// Wakes the thread to end.
    ended: Condvar,
}

/// Lists a namespace's nodes every so often in a thread of its own, under `SCHED_IDLE`.
pub struct BackgroundListing {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl BackgroundListing {
    /// How long dropping the listing waits for its thread to end.
    const END_WAIT: Duration = Duration::from_millis(50);

    /// Starts listing `ns` one `period` after the latest listing, the robot's own included
    /// (the first one period from now).
    pub fn spawn(ns: Namespace, period: Duration) -> std::io::Result<Self> {
        let shared = Arc::new(Shared::default());
        shared.latest_ns.store(monotonic_ns(), Ordering::Relaxed);
        let theirs = shared.clone();
        let thread = std::thread::Builder::new()
            .name("liveness".into())
            .spawn(move || list_until_stopped(&ns, period, &theirs))?;
        Ok(Self {
            shared,
            thread: Some(thread),
        })
    }

    /// The robot listed the nodes itself, beginning at `began_ns`: the next periodic listing
    /// comes a period after it. (Timed from the latest death told, as it was when the loop
    /// listed: a restarted robot is taken back ~300 ms after its restart, and taking it back
    /// sooner left stale shared memory when it was killed again while opening its ports.)
    pub fn listed_at(&self, began_ns: u64) {
        self.shared.latest_ns.fetch_max(began_ns, Ordering::Relaxed);
        self.shared.own_ns.fetch_max(began_ns, Ordering::Relaxed);
    }

    /// Whether the robot has listed the nodes itself yet.
    pub fn robot_listed(&self) -> bool {
        self.shared.own_ns.load(Ordering::Relaxed) != 0
    }

    /// The newest listing not yet taken (when it began, and the robots alive in it), if it
    /// began after the robot's own latest: one begun before it could bring a death back.
    pub fn take_new(&self) -> Option<Listing> {
        // busy: the thread is writing one; it is taken at the next look
        let (began, alive) = self.shared.newest.try_lock().ok()?.take()?;
        (began > self.shared.own_ns.load(Ordering::Relaxed)).then_some((began, alive))
    }
}

impl Drop for BackgroundListing {
    fn drop(&mut self) {
        *self
            .shared
            .stop
            .lock()
            .unwrap_or_else(PoisonError::into_inner) = true;
        self.shared.ended.notify_all();
        let Some(thread) = self.thread.take() else {
            return;
        };
        // Under SCHED_IDLE the thread may not run for seconds on a busy machine: wait a little
        // for it, then leave it to end with the process rather than hold the robot's exit up.
        let waiting_since = Instant::now();
        while !thread.is_finished() && waiting_since.elapsed() < Self::END_WAIT {
            std::thread::sleep(Duration::from_millis(1));
        }
        if thread.is_finished() {
            let _ = thread.join();
        }
    }
}

fn list_until_stopped(ns: &Namespace, period: Duration, shared: &Shared) {
    if let Err(e) = set_sched_policy(SchedPolicy::Idle) {
        debug!(error = %e, "the liveness listing runs under the robot's own policy");
    }
    let period_ns = u64::try_from(period.as_nanos()).unwrap_or(u64::MAX);
    while wait_until_due(shared, period_ns) {
        let began = monotonic_ns();
        shared.latest_ns.fetch_max(began, Ordering::Relaxed);
        match alive_robots(ns) {
            Ok(alive) => {
                *shared.newest.lock().unwrap_or_else(PoisonError::into_inner) =
                    Some((began, alive));
            }
            Err(e) => debug!(error = %e, "a liveness listing failed; the next one may not"),
        }
    }
}

/// Waits until a listing is due, one period after the latest; `false` when the listing is to
/// end instead. The stop lock is held only while waiting: a robot that ends while a listing
/// runs (slowly, at `SCHED_IDLE` on a busy machine) takes it at once and is not held up.
fn wait_until_due(shared: &Shared, period_ns: u64) -> bool {
    let mut stop = shared.stop.lock().unwrap_or_else(PoisonError::into_inner);
    loop {
        if *stop {
            return false;
        }
        let due = shared
            .latest_ns
            .load(Ordering::Relaxed)
            .saturating_add(period_ns);
        let now = monotonic_ns();
        if now >= due {
            return true;
        }
        // the robot may list meanwhile: the due time is looked at again after the wait
        stop = shared
            .ended
            .wait_timeout_while(stop, Duration::from_nanos(due - now), |stop| !*stop)
            .unwrap_or_else(PoisonError::into_inner)
            .0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use formation::RobotId;
    use ipc_types::RemovedOnDrop as Removed;

    #[test]
    fn a_listing_finds_the_live_robot_nodes_and_ends_when_dropped() -> anyhow::Result<()> {
        let removed = Removed(Namespace::new(&format!("liveness-{}", std::process::id()))?);
        let ns = removed.0.clone();
        let node = ns.create_node("robot-2")?;
        let _world = ns.create_node("world")?;
        let two = MemberSet::from_iter([RobotId::new(2)?]);
        assert_eq!(alive_robots(&ns)?, two);

        let listing = BackgroundListing::spawn(ns.clone(), Duration::from_millis(5))?;
        assert!(!listing.robot_listed());
        let mut got = None;
        for _ in 0..400 {
            got = got.or_else(|| listing.take_new().map(|(_, alive)| alive));
            if got.is_some() {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(got, Some(two));
        // a listing begun before the robot's own is not taken
        std::thread::sleep(Duration::from_millis(50));
        listing.listed_at(u64::MAX);
        assert!(listing.robot_listed());
        assert_eq!(listing.take_new(), None);
        // the robot's own listing puts the next periodic one a period after it
        let slow = BackgroundListing::spawn(ns.clone(), Duration::from_millis(300))?;
        for _ in 0..4 {
            std::thread::sleep(Duration::from_millis(100));
            slow.listed_at(monotonic_ns());
        }
        assert_eq!(
            slow.take_new(),
            None,
            "listed within a period of the robot's own"
        );
        drop(slow);
        drop(listing);
        drop(node);
        Ok(())
    }
}
