//! The peers Zenoh turned away: its QUIC links warn in its own log, in words about file
//! limits; the gateway takes those warnings and reports them as what they are, refused peers.

use std::sync::{Arc, Mutex};

use ipc_types::process::ExtraLayer;
use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::Layer;
use tracing_subscriber::filter::Targets;
use tracing_subscriber::layer::Context;

/// Where Zenoh's QUIC links log: the gateway reports these in its own words, and the log's
/// own lines leave them out.
pub const LINK_TARGETS: [&str; 2] = ["zenoh_link_quic", "zenoh_link_commons::quic"];
/// Warnings kept until the gateway looks: a peer that knocks in a loop cannot grow it.
const KEPT: usize = 64;

/// What Zenoh's QUIC links said, from warnings up.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkWarning {
    /// A peer's connection was turned away before it had a session (no certificate of the
    /// swarm's, or a handshake it did not finish): the cause Zenoh gave.
    Refused(String),
    /// Anything else.
    Other(String),
}

/// Zenoh's link warnings not yet reported, shared by the log and the gateway's loop.
#[derive(Clone, Default, Debug)]
pub struct Refusals(Arc<Mutex<Vec<LinkWarning>>>);

impl Refusals {
    /// The log layer that hears them.
    pub fn layer(&self) -> ExtraLayer {
        let targets = LINK_TARGETS.iter().fold(Targets::new(), |t, target| {
            t.with_target(*target, Level::WARN)
        });
        Box::new(Hears(self.clone()).with_filter(targets))
    }

    /// The directives that leave them out of the log's own lines.
    pub fn quiet() -> Vec<String> {
        LINK_TARGETS.iter().map(|t| format!("{t}=off")).collect()
    }

    /// Takes what was heard since the last look.
    pub fn take(&self) -> Vec<LinkWarning> {
        self.0
            .lock()
            .map(|mut heard| std::mem::take(&mut *heard))
            .unwrap_or_default()
    }

    fn push(&self, warning: LinkWarning) {
        if let Ok(mut heard) = self.0.lock()
            && heard.len() < KEPT
        {
            heard.push(warning);
        }
    }
}

/// What the accept loop of a QUIC listener adds to the error of a connection it turned away.
const ACCEPT_HINT: &str = "Hint: increase the system open file limit.";

/// What a warning of Zenoh's link says.
pub fn read_warning(message: &str) -> LinkWarning {
    match message.strip_suffix(ACCEPT_HINT) {
        Some(cause) => LinkWarning::Refused(cause.trim_end().trim_end_matches('.').to_string()),
        None if message.starts_with("Cannot accept QUIC connection") => {
            LinkWarning::Refused(message.to_string())
        }
        None => LinkWarning::Other(message.to_string()),
    }
}

struct Hears(Refusals);

#[derive(Default)]
struct Message(String);

impl Visit for Message {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            self.0 = format!("{value:?}");
        }
    }

    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" {
            self.0 = value.to_string();
        }
    }
}

impl<S: Subscriber> Layer<S> for Hears {
    fn on_event(&self, event: &Event<'_>, _ctx: Context<'_, S>) {
        let mut message = Message::default();
        event.record(&mut message);
        self.0.push(read_warning(&message.0));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tracing_subscriber::layer::SubscriberExt;

    #[test]
    fn a_link_warning_is_heard_in_its_own_words() {
        let refusals = Refusals::default();
        let subscriber = tracing_subscriber::registry().with(Some(refusals.layer()));
        tracing::subscriber::with_default(subscriber, || {
            tracing::warn!(
                target: "zenoh_link_commons::quic::unicast",
                "QUIC acceptor failed: ConnectionLost(UnknownIssuer) {ACCEPT_HINT}"
            );
            tracing::warn!(target: "zenoh_link_quic::unicast", "Cannot monitor expiration");
            tracing::info!(target: "zenoh_link_quic::unicast", "not a warning");
            tracing::warn!(target: "zenoh_transport", "not the link");
        });
        assert_eq!(
            refusals.take(),
            vec![
                LinkWarning::Refused("QUIC acceptor failed: ConnectionLost(UnknownIssuer)".into()),
                LinkWarning::Other("Cannot monitor expiration".into()),
            ]
        );
        assert!(refusals.take().is_empty());
    }
}
