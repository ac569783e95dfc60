//! Who a gateway lets in, as Zenoh configuration: QUIC, with mutual TLS and the swarm's
//! credentials,
//! so a peer without a certificate of the swarm's authority never gets a session, and access
//! control by the name in a peer's certificate, so that the only keys that cross are the
//! swarm's own, and a host publishes only under its own name.

use swarm_config::HostLayout;
use swarm_credentials::HostCredentials;

use crate::routes::{alive_keys, gateway_key, gateway_keys, sample_keys};

/// How a gateway's links are made.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkSecurity {
    /// QUIC with mutual TLS and this host's credentials, and access control by certificate
    /// name.
    Tls(HostCredentials),
    /// Plain TCP: any process that reaches the port may join (for a trusted network only).
    Insecure,
}

impl LinkSecurity {
    /// The Zenoh protocol of the gateways' endpoints.
    pub fn protocol(&self) -> &'static str {
        match self {
            Self::Tls(_) => "quic",
            Self::Insecure => "tcp",
        }
    }
}

fn quoted(s: impl std::fmt::Display) -> String {
    format!(
        "\"{}\"",
        s.to_string().replace('\\', "\\\\").replace('"', "\\\"")
    )
}

fn list(items: impl IntoIterator<Item = String>) -> String {
    format!("[{}]", items.into_iter().collect::<Vec<_>>().join(","))
}

/// The Zenoh settings (key, JSON5 value) that make a gateway of `swarm` over `layout` admit
/// only what `security` allows.
pub fn settings(
    swarm: &str,
    layout: &HostLayout,
    security: &LinkSecurity,
) -> Vec<(String, String)> {
    let LinkSecurity::Tls(own) = security else {
        return Vec::new();
    };
    let tls = |k: &str| format!("transport/link/tls/{k}");
    let path = |p: &std::path::Path| quoted(p.display());
    vec![
        (tls("root_ca_certificate"), path(&own.authority)),
        (tls("listen_certificate"), path(&own.certificate)),
        (tls("listen_private_key"), path(&own.key)),
        (tls("connect_certificate"), path(&own.certificate)),
        (tls("connect_private_key"), path(&own.key)),
        (tls("enable_mtls"), "true".to_string()),
        (tls("verify_name_on_connect"), "true".to_string()),
        ("access_control".to_string(), access_control(swarm, layout)),
    ]
}

/// Every host may hear the swarm's keys and ask about them; host `h` may publish samples and
/// declare liveliness only under its own name; nothing else crosses, either way.
fn access_control(swarm: &str, layout: &HostLayout) -> String {
    let swarm_keys = list([sample_keys(swarm), alive_keys(swarm), gateway_keys(swarm)].map(quoted));
    let rule = |id: &str, messages: &[&str], flow: &str, keys: &str| {
        format!(
            "{{id:{},messages:{},flows:[\"{flow}\"],permission:\"allow\",key_exprs:{keys}}}",
            quoted(id),
            list(messages.iter().map(quoted))
        )
    };
    let everything = [
        "put",
        "delete",
        "declare_subscriber",
        "declare_liveliness_subscriber",
        "liveliness_token",
        "liveliness_query",
        "query",
        "reply",
    ];
    let mut rules = vec![
        rule("out", &everything, "egress", &swarm_keys),
        rule(
            "hear",
            &[
                "declare_subscriber",
                "declare_liveliness_subscriber",
                "liveliness_query",
                "reply",
            ],
            "ingress",
            &swarm_keys,
        ),
    ];
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for h in &layout.host {
        let own = list(
            [
                format!("cirba/{swarm}/{}/**", h.name),
                format!("cirba-alive/{swarm}/{}/**", h.name),
                gateway_key(swarm, &h.name),
            ]
            .map(quoted),
        );
        let (rule_id, subject_id) = (format!("from-{}", h.name), format!("host-{}", h.name));
        rules.push(rule(
            &rule_id,
            &["put", "liveliness_token"],
            "ingress",
            &own,
        ));
        subjects.push(format!(
            "{{id:{},cert_common_names:[{}]}}",
            quoted(&subject_id),
            quoted(&h.name)
        ));
        policies.push(format!(
            "{{rules:[\"out\",\"hear\",{}],subjects:[{}]}}",
            quoted(&rule_id),
            quoted(&subject_id)
        ));
    }
    format!(
        "{{enabled:true,default_permission:\"deny\",rules:{},subjects:{},policies:{}}}",
        list(rules),
        list(subjects),
        list(policies)
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    const TWO: &str = "[[host]]\nname = \"a\"\naddress = \"10.77.0.1\"\nrobots = [1, 2]\nworld = true\n\n[[host]]\nname = \"b\"\naddress = \"10.77.0.2\"\nrobots = [3]\n";

    fn tls() -> LinkSecurity {
        LinkSecurity::Tls(HostCredentials {
            authority: PathBuf::from("/c/ca.pem"),
            certificate: PathBuf::from("/c/a.pem"),
            key: PathBuf::from("/c/a.key"),
        })
    }

    #[test]
    fn zenoh_takes_every_setting() {
        let layout = HostLayout::from_toml(TWO, "hosts.toml", 3).unwrap();
        let mut config = zenoh::Config::default();
        let all = settings("s1", &layout, &tls());
        assert_eq!(all.len(), 8);
        for (key, value) in all {
            config
                .insert_json5(&key, &value)
                .unwrap_or_else(|e| panic!("{key} = {value}: {e}"));
        }
    }

    #[test]
    fn a_host_publishes_only_under_its_own_name() {
        let layout = HostLayout::from_toml(TWO, "hosts.toml", 3).unwrap();
        let acl = access_control("s1", &layout);
        assert!(acl.contains("default_permission:\"deny\""));
        assert!(acl.contains(
            "{id:\"from-b\",messages:[\"put\",\"liveliness_token\"],flows:[\"ingress\"],permission:\"allow\",key_exprs:[\"cirba/s1/b/**\",\"cirba-alive/s1/b/**\",\"cirba-gateway/s1/b\"]}"
        ));
        assert!(acl.contains("{rules:[\"out\",\"hear\",\"from-b\"],subjects:[\"host-b\"]}"));
        assert!(acl.contains("{id:\"host-b\",cert_common_names:[\"b\"]}"));
    }

    #[test]
    fn an_insecure_gateway_sets_nothing() {
        let layout = HostLayout::from_toml(TWO, "hosts.toml", 3).unwrap();
        assert!(settings("s1", &layout, &LinkSecurity::Insecure).is_empty());
        assert_eq!(LinkSecurity::Insecure.protocol(), "tcp");
        assert_eq!(tls().protocol(), "quic");
    }
}
