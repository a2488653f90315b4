//! Zenoh sessions and key expressions: the bridge's from `[bridge]`, a consumer's for one endpoint.
//!
//! Every [`zenoh::Config`] built here sets multicast scouting explicitly (Zenoh's stock config
//! scouts by UDP multicast on the LAN) and lists its listen endpoints explicitly (an empty list
//! would let a peer listen on every interface).

use velofcn_config::{BridgeConfig, ZenohMode};
use zenoh::Wait;
use zenoh::key_expr::KeyExpr;

/// A Zenoh config or session that could not be made.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// Zenoh rejected a config value.
    #[error("zenoh config {key} = {value}: {reason}")]
    Config {
        /// The Zenoh config key (`listen/endpoints`, ...).
        key: &'static str,
        /// The JSON5 value given.
        value: String,
        /// Zenoh's message.
        reason: String,
    },
    /// The session did not open.
    #[error("zenoh session ({mode}, listen {listen:?}, connect {connect:?}): {reason}")]
    Open {
        /// `peer` or `client`.
        mode: &'static str,
        /// Listen endpoints.
        listen: Vec<String>,
        /// Connect endpoints.
        connect: Vec<String>,
        /// Zenoh's message (an endpoint already in use, an unreachable router, ...).
        reason: String,
    },
    /// A key expression is not valid for Zenoh (a prefix with `*`, `$`, `#`, `?` or an empty chunk).
    #[error("key expression {key:?} (from prefix {prefix:?}): {reason}")]
    Key {
        /// The key expression.
        key: String,
        /// The prefix it was made from.
        prefix: String,
        /// Zenoh's message.
        reason: String,
    },
}

/// The settings of one session (the bridge's, from `[bridge]`, or a consumer's).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SessionSpec {
    /// Peer or client.
    pub mode: ZenohMode,
    /// Listen endpoints (exactly these).
    pub listen: Vec<String>,
    /// Connect endpoints, retried while unreachable.
    pub connect: Vec<String>,
    /// Multicast scouting on the LAN.
    pub multicast_scouting: bool,
    /// Gossip scouting.
    pub gossip: bool,
}

impl From<&BridgeConfig> for SessionSpec {
    fn from(b: &BridgeConfig) -> Self {
        Self {
            mode: b.mode,
            listen: b.listen.clone(),
            connect: b.connect.clone(),
            multicast_scouting: b.multicast_scouting,
            gossip: b.gossip,
        }
    }
}

impl SessionSpec {
    /// A consumer: a client of `endpoint` (the bridge, or a router), listening nowhere, scouting
    /// off. It fails to open while `endpoint` is unreachable.
    pub fn client_of(endpoint: &str) -> Self {
        Self {
            mode: ZenohMode::Client,
            listen: Vec::new(),
            connect: vec![endpoint.to_string()],
            multicast_scouting: false,
            gossip: false,
        }
    }

    fn mode_name(&self) -> &'static str {
        match self.mode {
            ZenohMode::Peer => "peer",
            ZenohMode::Client => "client",
        }
    }

    /// The Zenoh config. A peer retries its connect endpoints in the background (Zenoh's default);
    /// a client's open fails at once while its router is unreachable (the bridge then retries).
    pub fn config(&self) -> Result<zenoh::Config, SessionError> {
        let mut c = zenoh::Config::default();
        let list = |v: &[String]| serde_json::Value::from(v.to_vec()).to_string();
        let mut set = |key: &'static str, value: String| {
            c.insert_json5(key, &value)
                .map_err(|e| SessionError::Config {
                    key,
                    value,
                    reason: e.to_string(),
                })
        };
        set("mode", format!("{:?}", self.mode_name()))?;
        set("listen/endpoints", list(&self.listen))?;
        set("connect/endpoints", list(&self.connect))?;
        set(
            "scouting/multicast/enabled",
            self.multicast_scouting.to_string(),
        )?;
        set("scouting/gossip/enabled", self.gossip.to_string())?;
        Ok(c)
    }

    /// Opens the session.
    pub fn open(&self) -> Result<zenoh::Session, SessionError> {
        let fail = |reason: String| SessionError::Open {
            mode: self.mode_name(),
            listen: self.listen.clone(),
            connect: self.connect.clone(),
            reason,
        };
        zenoh::open(self.config()?)
            .wait()
            .map_err(|e| fail(e.to_string()))
    }
}

/// The bridge's key expressions for the iceoryx2 service prefix `prefix`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    /// `velofcn/<prefix>/detections`.
    pub detections: KeyExpr<'static>,
    /// `velofcn/<prefix>/tracks`.
    pub tracks: KeyExpr<'static>,
    /// `velofcn/<prefix>/points`.
    pub points: KeyExpr<'static>,
}

/// `velofcn/<prefix>/<leaf>`, the prefix without its leading and trailing `/` (an empty prefix:
/// `velofcn/<leaf>`).
pub fn key_name(prefix: &str, leaf: &str) -> String {
    let p = prefix.trim_matches('/');
    if p.is_empty() {
        format!("velofcn/{leaf}")
    } else {
        format!("velofcn/{p}/{leaf}")
    }
}

impl Keys {
    /// The keys of `prefix` (the `[ipc] prefix` or `--prefix`), checked.
    pub fn new(prefix: &str) -> Result<Self, SessionError> {
        let key = |leaf| {
            let name = key_name(prefix, leaf);
            KeyExpr::try_from(name.clone()).map_err(|e| SessionError::Key {
                key: name,
                prefix: prefix.into(),
                reason: e.to_string(),
            })
        };
        Ok(Self {
            detections: key("detections")?,
            tracks: key("tracks")?,
            points: key("points")?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_follow_the_prefix() {
        let k = Keys::new("velofcn_it_bridge_1_0/").unwrap();
        assert_eq!(
            k.detections.as_str(),
            "velofcn/velofcn_it_bridge_1_0/detections"
        );
        assert_eq!(k.tracks.as_str(), "velofcn/velofcn_it_bridge_1_0/tracks");
        assert_eq!(Keys::new("").unwrap().points.as_str(), "velofcn/points");
        assert_eq!(key_name("/a/b/", "tracks"), "velofcn/a/b/tracks");
        let e = Keys::new("a*b/").unwrap_err().to_string();
        assert!(e.contains("velofcn/a*b/detections"), "{e}");
        assert!(Keys::new("a//b").is_err());
    }

    #[test]
    fn configs_are_loopback_and_never_scout_by_multicast() {
        let spec = SessionSpec::from(&BridgeConfig::default());
        let c = spec.config().unwrap();
        let get = |k: &str| c.get_json(k).unwrap();
        assert_eq!(get("scouting/multicast/enabled"), "false");
        assert_eq!(get("scouting/gossip/enabled"), "false");
        assert_eq!(get("mode"), "\"peer\"");
        assert_eq!(get("listen/endpoints"), "[\"tcp/127.0.0.1:7447\"]");
        let c = SessionSpec::client_of("tcp/127.0.0.1:7999")
            .config()
            .unwrap();
        assert_eq!(c.get_json("scouting/multicast/enabled").unwrap(), "false");
        assert_eq!(c.get_json("listen/endpoints").unwrap(), "[]");
        assert_eq!(
            c.get_json("connect/endpoints").unwrap(),
            "[\"tcp/127.0.0.1:7999\"]"
        );
        let bad = SessionSpec {
            listen: vec!["nonsense".into()],
            ..spec
        };
        let e = bad.config().unwrap_err().to_string();
        assert!(
            e.starts_with("zenoh config listen/endpoints = [\"nonsense\"]"),
            "{e}"
        );
    }
}
