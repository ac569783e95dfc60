//! What every process of a swarm sets up the same way: its log, its clock, its file limits.

use std::io::IsTerminal;

use tracing_subscriber::layer::{Layered, SubscriberExt};
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{EnvFilter, Layer, Registry};

/// How a process writes its log to stderr.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LogFormat {
    /// Lines for people (colour on a terminal).
    #[default]
    Human,
    /// One JSON object per line.
    Json,
}

impl std::str::FromStr for LogFormat {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "human" => Ok(LogFormat::Human),
            "json" => Ok(LogFormat::Json),
            other => Err(format!(
                "log format `{other}` is neither `human` nor `json`"
            )),
        }
    }
}

/// Starts the log of process `name`: filtered by `RUST_LOG` (default `info`), every line naming
/// the process. iceoryx2's own messages arrive through `tracing` too, from warnings up unless
/// `IOX2_LOG_LEVEL` says otherwise.
///
/// Returns the guard of the span that names the process; keep it for the process's life.
pub fn init_logging(name: &str, format: LogFormat) -> tracing::span::EnteredSpan {
    init_logging_with(name, format, None, &[])
}

/// A layer a process adds to its log of its own, that sees every event whatever `RUST_LOG`
/// says (the gateway hears Zenoh's refusals of peers with one).
pub type ExtraLayer = Box<dyn Layer<Registry> + Send + Sync>;

/// [`init_logging`], with `extra` beside the lines on stderr, and the `quiet` directives (such
/// as `zenoh_link_tls=off`) laid over `RUST_LOG` for those lines: what `extra` reports in its
/// own words is not printed twice.
pub fn init_logging_with(
    name: &str,
    format: LogFormat,
    extra: Option<ExtraLayer>,
    quiet: &[&str],
) -> tracing::span::EnteredSpan {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Warn);
    let mut filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    for directive in quiet {
        if let Ok(d) = directive.parse() {
            filter = filter.add_directive(d);
        }
    }
    let lines = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_target(false);
    let lines: Box<dyn Layer<Layered<Option<ExtraLayer>, Registry>> + Send + Sync> = match format {
        LogFormat::Human => Box::new(lines.with_ansi(std::io::stderr().is_terminal())),
        LogFormat::Json => Box::new(lines.json()),
    };
    // a second initialisation (tests that run several processes' code) keeps the first
    let _ = tracing_subscriber::registry()
        .with(extra)
        .with(lines.with_filter(filter))
        .try_init();
    tracing::info_span!("process", name = %name).entered()
}

/// CLOCK_MONOTONIC in nanoseconds: one clock for every process on the host, unlike `Instant`.
pub fn monotonic_ns() -> u64 {
    match nix::time::clock_gettime(nix::time::ClockId::CLOCK_MONOTONIC) {
        Ok(t) => (t.tv_sec() as u64) * 1_000_000_000 + t.tv_nsec() as u64,
        // CLOCK_MONOTONIC is always present on Linux; 0 makes a bad stamp obvious
        Err(_) => 0,
    }
}

/// CPU this process has used so far, user and system, in seconds: what it says when it stops,
/// so that a benchmark reads each process's own cost rather than sampling it from outside.
pub fn cpu_seconds() -> f64 {
    use nix::sys::resource::{UsageWho, getrusage};
    let seconds = |t: nix::sys::time::TimeVal| t.tv_sec() as f64 + t.tv_usec() as f64 * 1e-6;
    getrusage(UsageWho::RUSAGE_SELF)
        .map_or(0.0, |u| seconds(u.user_time()) + seconds(u.system_time()))
}

/// Set for good once SIGINT or SIGTERM asked this process to stop: iceoryx2 forgets the
/// request as soon as it has been looked at once.
static STOP_ASKED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Sleeps `duration` on `node`, as a supervisor's loop does between looks; `false` once SIGINT
/// or SIGTERM asked the process to stop, and on every call after. iceoryx2 catches other
/// signals too (SIGCONT, SIGURG, SIGUSR1, …), and one of those only cuts the sleep short: a
/// fault benchmark that took it for Ctrl-C gave up a fault.
pub fn pause<S: iceoryx2::service::Service>(
    node: &iceoryx2::node::Node<S>,
    duration: std::time::Duration,
) -> bool {
    use iceoryx2::node::NodeWaitFailure;
    use std::sync::atomic::Ordering;
    if STOP_ASKED.load(Ordering::Relaxed) {
        return false;
    }
    let go_on = match node.wait(duration) {
        Ok(()) => true,
        // a zero wait looks at the termination request before it sleeps
        Err(NodeWaitFailure::Interrupt) => node.wait(std::time::Duration::ZERO).is_ok(),
        Err(_) => false,
    };
    if !go_on {
        STOP_ASKED.store(true, Ordering::Relaxed);
    }
    go_on
}

/// Set by a supervisor (the launcher, the test harness) in its children's environment: a child
/// that sees it dies with its supervisor, however the supervisor dies.
pub const EXIT_WITH_PARENT_ENV: &str = "CIRBA_EXIT_WITH_PARENT";

/// Makes this process die with its parent when [`EXIT_WITH_PARENT_ENV`] asks for it, so that a
/// supervisor killed by SIGKILL leaves no swarm process behind.
pub fn exit_with_parent_if_asked() {
    if std::env::var_os(EXIT_WITH_PARENT_ENV).is_none() {
        return;
    }
    let _ = nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGKILL);
    // the parent may have died before the request took effect
    if nix::unistd::getppid() == nix::unistd::Pid::from_raw(1) {
        std::process::exit(1);
    }
}

/// Raises the soft limit of open files to the hard limit: a world with many robots holds a few
/// descriptors per port. Returns the new soft limit.
pub fn raise_file_limit() -> Option<u64> {
    use nix::sys::resource::{Resource, getrlimit, setrlimit};
    let (soft, hard) = getrlimit(Resource::RLIMIT_NOFILE).ok()?;
    if soft < hard {
        setrlimit(Resource::RLIMIT_NOFILE, hard, hard).ok()?;
    }
    Some(hard.max(soft))
}

/// A Linux scheduling policy of a swarm process (sched(7)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SchedPolicy {
    /// `SCHED_OTHER`: the default; a woken process may preempt the one running.
    Other,
    /// `SCHED_BATCH`: a woken process does not preempt the one running; it runs when that one
    /// sleeps or its slice ends.
    Batch,
    /// `SCHED_IDLE`: runs only on a CPU nobody else wants, and gives it up to any other
    /// policy's thread at once.
    Idle,
    /// Any other policy (`SCHED_FIFO`, `SCHED_RR`, …), by its number.
    Unlisted(i32),
}

impl SchedPolicy {
    fn code(self) -> i32 {
        match self {
            SchedPolicy::Other => libc::SCHED_OTHER,
            SchedPolicy::Batch => libc::SCHED_BATCH,
            SchedPolicy::Idle => libc::SCHED_IDLE,
            SchedPolicy::Unlisted(n) => n,
        }
    }

    fn of_code(code: i32) -> Self {
        match code {
            libc::SCHED_OTHER => SchedPolicy::Other,
            libc::SCHED_BATCH => SchedPolicy::Batch,
            libc::SCHED_IDLE => SchedPolicy::Idle,
            n => SchedPolicy::Unlisted(n),
        }
    }
}

/// Why a scheduling policy could not be set or read.
#[derive(Debug, thiserror::Error)]
pub enum SchedError {
    /// The kernel refused the policy (a seccomp filter, say).
    #[error("the kernel refused scheduling policy {policy:?} for this thread: {cause}")]
    Refused {
        /// The policy asked for.
        policy: SchedPolicy,
        /// What the kernel said.
        cause: std::io::Error,
    },
    /// `/proc/<pid>/stat` could not be read or did not hold a policy.
    #[error("no scheduling policy readable for pid {pid} from /proc: {why}")]
    Unreadable {
        /// The process.
        pid: u32,
        /// What was wrong.
        why: String,
    },
}

/// Puts the calling thread (and the threads it starts later) under `policy`, at the normal
/// priority. `Other`, `Batch` and `Idle` need no privilege (leaving `Idle` may).
pub fn set_sched_policy(policy: SchedPolicy) -> Result<(), SchedError> {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: `param` is a valid, initialised sched_param that outlives the call, and pid 0
    // names the calling thread; the call reads nothing else of this process's memory.
    #[allow(unsafe_code)]
    let rc = unsafe { libc::sched_setscheduler(0, policy.code(), &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(SchedError::Refused {
            policy,
            cause: std::io::Error::last_os_error(),
        })
    }
}

/// The scheduling policy of process `pid`'s main thread, as `/proc/<pid>/stat` gives it.
pub fn sched_policy_of(pid: u32) -> Result<SchedPolicy, SchedError> {
    let unreadable = |why: String| SchedError::Unreadable { pid, why };
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map_err(|e| unreadable(e.to_string()))?;
    // the command name (field 2) may hold spaces and parentheses: count from its end
    let rest = stat
        .rsplit_once(')')
        .map(|(_, r)| r)
        .ok_or_else(|| unreadable("no `)` after the command name".into()))?;
    // fields from 3 (state) on; the policy is field 41
    let policy = rest
        .split_whitespace()
        .nth(41 - 3)
        .ok_or_else(|| unreadable("fewer than 41 fields".into()))?;
    let code = policy
        .parse::<i32>()
        .map_err(|e| unreadable(format!("policy field `{policy}`: {e}")))?;
    Ok(SchedPolicy::of_code(code))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_thread_set_to_batch_reads_back_as_batch_and_others_keep_theirs() {
        let before = sched_policy_of(std::process::id()).unwrap();
        let (tid, seen) = std::thread::spawn(|| {
            set_sched_policy(SchedPolicy::Batch).unwrap();
            let tid = nix::unistd::gettid().as_raw() as u32;
            // /proc/<tid>/stat names a thread as well as a process
            (tid, sched_policy_of(tid).unwrap())
        })
        .join()
        .unwrap();
        assert_ne!(tid, std::process::id());
        assert_eq!(seen, SchedPolicy::Batch);
        assert_eq!(sched_policy_of(std::process::id()).unwrap(), before);
        let back = std::thread::spawn(|| {
            set_sched_policy(SchedPolicy::Batch).unwrap();
            set_sched_policy(SchedPolicy::Other).unwrap();
            sched_policy_of(nix::unistd::gettid().as_raw() as u32).unwrap()
        })
        .join()
        .unwrap();
        assert_eq!(back, SchedPolicy::Other);
    }

    #[test]
    fn a_thread_set_to_idle_reads_back_as_idle() {
        let seen = std::thread::spawn(|| {
            set_sched_policy(SchedPolicy::Idle).unwrap();
            sched_policy_of(nix::unistd::gettid().as_raw() as u32).unwrap()
        })
        .join()
        .unwrap();
        assert_eq!(seen, SchedPolicy::Idle);
        assert_ne!(
            sched_policy_of(std::process::id()).unwrap(),
            SchedPolicy::Idle
        );
    }

    #[test]
    fn a_pid_without_a_process_is_unreadable_not_a_policy() {
        // pid_max is at most 2^22 on Linux
        let err = sched_policy_of(u32::MAX).unwrap_err();
        assert!(matches!(err, SchedError::Unreadable { .. }), "{err}");
    }

    #[test]
    fn the_monotonic_clock_advances() {
        let a = monotonic_ns();
        let b = monotonic_ns();
        assert!(a > 0 && b >= a);
    }

    #[test]
    fn a_signal_that_asks_nothing_only_cuts_a_pause_short() {
        use std::sync::Arc;
        use std::sync::atomic::{AtomicBool, Ordering};
        use std::time::{Duration, Instant};

        let ns = crate::Namespace::new("pause-test").unwrap();
        let node = ns.create_node("pause").unwrap();
        let main = nix::sys::pthread::pthread_self();
        let done = Arc::new(AtomicBool::new(false));
        let poker = {
            let done = done.clone();
            std::thread::spawn(move || {
                while !done.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(10));
                    let _ =
                        nix::sys::pthread::pthread_kill(main, nix::sys::signal::Signal::SIGCONT);
                }
            })
        };
        let start = Instant::now();
        // iceoryx2 catches SIGCONT: the plain wait ends with an error, as for Ctrl-C
        let plain = node.wait(Duration::from_secs(5));
        let paused = pause(&node, Duration::from_secs(5));
        let took = start.elapsed();
        done.store(true, Ordering::Relaxed);
        poker.join().unwrap();
        drop(node);
        ns.remove_files().unwrap();
        assert!(plain.is_err(), "SIGCONT did not cut the wait short");
        assert!(paused, "SIGCONT was taken for a request to stop");
        assert!(took < Duration::from_secs(5), "{took:?}");
    }

    #[test]
    fn log_formats_parse() {
        assert_eq!("json".parse::<LogFormat>(), Ok(LogFormat::Json));
        assert!("xml".parse::<LogFormat>().is_err());
    }
}
