//! The Zenoh side: the session (peer mode, explicit endpoints, no scouting), the key expressions
//! of a run and the envelope every message carries.
//!
//! # Keys
//! A message on key `K` is a sample (or an event) of the iceoryx2 service named `K`:
//! - `rfs/<run>/<topic>`: one sample of the topic, the same fixed-layout bytes as in shared
//!   memory (bulk topics: the 32-byte [`wire::Header`] followed by `count` records);
//! - `<service>/event`: a notification of the service's event (its payload the event id, 8 bytes
//!   little-endian): a topic's wake-up, a stage's doorbell (`rfs/<run>/wake/<stage>/event`), a
//!   heartbeat (`rfs/<run>/heartbeat/event`);
//! - `rfs/<run>/bridge/...`: the bridges' own messages ([`control`]).
//!
//! Every message has an attachment, [`Envelope`]: the incarnation of the exporting bridge it
//! belongs to and the iceoryx2 type name of the payload, so a payload of another layout or
//! version is refused by name before its bytes are looked at.
//!
//! # Order
//! One session publishes everything of a direction at one priority over one link: Zenoh keeps
//! the order of such messages across keys, so a wake-up relayed after a sample arrives after it.

use std::path::PathBuf;

use anyhow::{Context, Result, anyhow, bail};
use wire::RunId;
use zenoh::Wait;

/// Where this bridge listens and whom it connects to.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct NetArgs {
    /// Zenoh endpoint to listen on (repeatable), e.g. tcp/0.0.0.0:7447.
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Zenoh endpoint of the peer to connect to (repeatable), e.g. tcp/hostA:7447.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// A Zenoh configuration file (JSON5), e.g. for TLS and authentication (README, "Across
    /// hosts"). Scouting stays off; --listen and --connect replace its endpoints when given.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
}

fn set(c: &mut zenoh::Config, key: &str, json: &str) -> Result<()> {
    c.insert_json5(key, json).map_err(|e| {
        anyhow!(
            "Zenoh configuration {key} = {json}: {}",
            plain(&e.to_string())
        )
    })
}

/// A Zenoh error in the user's words: its `Debug` wrappers (`Json5Err(Message { msg: "..",
/// .. })`) and the source locations it appends (` at /path/to/zenoh/src/x.rs:615.`) removed.
pub fn plain(msg: &str) -> String {
    let mut s = msg.to_string();
    // The innermost `msg: "..."` of a Debug dump is the message.
    while let Some(i) = s.find("msg: \"") {
        let body = &s[i + 6..];
        let mut out = String::new();
        let mut chars = body.chars();
        while let Some(c) = chars.next() {
            match c {
                '\\' => {
                    if let Some(n) = chars.next() {
                        out.push(n);
                    }
                }
                '"' => break,
                c => out.push(c),
            }
        }
        s = out;
    }
    // " at <path>.rs:<line>." (one per error in the chain).
    while let Some(i) = s.find(" at ") {
        let rest = &s[i + 4..];
        let end = rest.find(|c: char| c.is_whitespace()).unwrap_or(rest.len());
        let word = rest[..end].trim_end_matches('.');
        let is_location = word
            .rsplit_once(':')
            .is_some_and(|(f, l)| f.ends_with(".rs") && l.chars().all(|c| c.is_ascii_digit()));
        if !is_location {
            break;
        }
        s = format!("{}{}", &s[..i], &rest[end..]);
    }
    s.trim().trim_end_matches('.').to_string()
}

/// Checks the endpoints given with `flag`, in the user's words.
fn check_endpoints(flag: &str, v: &[String]) -> Result<()> {
    for e in v {
        wire::endpoint::parse(e).map_err(|why| anyhow!("{flag}: {why}"))?;
    }
    Ok(())
}

/// The endpoints a configuration file lists under `section` (`listen` or `connect`): an
/// array, or one array per mode.
fn file_endpoints(v: &serde_json::Value, section: &str) -> Vec<String> {
    let strings = |a: &serde_json::Value| -> Vec<String> {
        a.as_array()
            .map(|a| {
                a.iter()
                    .map(|e| e.as_str().map_or_else(|| e.to_string(), String::from))
                    .collect()
            })
            .unwrap_or_default()
    };
    match v.get(section).and_then(|s| s.get("endpoints")) {
        Some(a @ serde_json::Value::Array(_)) => strings(a),
        Some(serde_json::Value::Object(modes)) => modes.values().flat_map(strings).collect(),
        _ => Vec::new(),
    }
}

/// Reads a Zenoh configuration file: every error names the file and, for a syntax error, the
/// line and column, without Zenoh's debug dumps.
fn read_config_file(p: &std::path::Path) -> Result<zenoh::Config> {
    let name = p.display();
    let text = std::fs::read_to_string(p)
        .with_context(|| format!("reading the Zenoh configuration {name}"))?;
    if text.trim().is_empty() {
        bail!("the Zenoh configuration {name} is empty");
    }
    let value: serde_json::Value = json5::from_str(&text).map_err(|e| {
        let json5::Error::Message { msg, location } = &e;
        // pest's message is a drawing of the line; its last line says what was expected.
        let what = msg
            .lines()
            .rev()
            .find_map(|l| l.trim().strip_prefix("= "))
            .unwrap_or(msg.lines().next().unwrap_or_default())
            .to_string();
        match location {
            Some(l) => anyhow!(
                "the Zenoh configuration {name}, line {}, column {}: not JSON5 ({what})",
                l.line,
                l.column
            ),
            None => anyhow!("the Zenoh configuration {name}: not JSON5 ({what})"),
        }
    })?;
    if !value.is_object() {
        bail!("the Zenoh configuration {name}: not a JSON5 object ({{ ... }})");
    }
    for section in ["listen", "connect"] {
        check_endpoints(
            &format!("the Zenoh configuration {name}, {section}.endpoints"),
            &file_endpoints(&value, section),
        )?;
    }
    zenoh::Config::from_json5(&text)
        .map_err(|e| anyhow!("the Zenoh configuration {name}: {}", plain(&e.to_string())))
}

fn json_list(v: &[String]) -> String {
    serde_json::to_string(v).unwrap_or_else(|_| "[]".into())
}

impl NetArgs {
    /// The Zenoh configuration: peer mode, the endpoints given, multicast scouting and gossip
    /// off (the bridge talks to the configured peers only), quick reconnection.
    pub fn config(&self) -> Result<zenoh::Config> {
        check_endpoints("--listen", &self.listen)?;
        check_endpoints("--connect", &self.connect)?;
        let mut c = match &self.zenoh_config {
            Some(p) => read_config_file(p)?,
            None => zenoh::Config::default(),
        };
        set(&mut c, "mode", "\"peer\"")?;
        // Without a file nothing is listened on unless asked (a Zenoh peer would listen on
        // every interface by default).
        if self.zenoh_config.is_none() || !self.listen.is_empty() {
            set(&mut c, "listen/endpoints", &json_list(&self.listen))?;
        }
        if self.zenoh_config.is_none() || !self.connect.is_empty() {
            set(&mut c, "connect/endpoints", &json_list(&self.connect))?;
        }
        set(&mut c, "scouting/multicast/enabled", "false")?;
        set(&mut c, "scouting/gossip/enabled", "false")?;
        // A peer that is not up yet (or gone) is retried in the background, every 100 ms at
        // first, at most every 250 ms (a peer's default connect timeout is unbounded).
        set(&mut c, "connect/exit_on_failure", "false")?;
        set(
            &mut c,
            "connect/retry",
            "{ period_init_ms: 100, period_max_ms: 250, period_increase_factor: 1.5 }",
        )?;
        Ok(c)
    }

    /// Opens the session. When it has no peer once open (Zenoh gives a connect endpoint that
    /// is up the moment to answer), each endpoint it connects to is tried once with a plain TCP
    /// connection, and one that nothing listens on is warned about (Zenoh goes on trying it in
    /// the background: the other side may start later).
    pub fn open(&self) -> Result<zenoh::Session> {
        if self.listen.is_empty() && self.connect.is_empty() && self.zenoh_config.is_none() {
            bail!("give --listen ENDPOINT or --connect ENDPOINT (e.g. tcp/0.0.0.0:7447)");
        }
        let config = self
            .config()
            .map_err(|e| anyhow::Error::new(BadConfig(format!("{e:#}"))))?;
        let session = zenoh::open(config)
            .wait()
            .map_err(|e| anyhow!("opening the Zenoh session: {}", plain(&e.to_string())))?;
        if session.info().peers_zid().wait().next().is_none() {
            let connect = match (&self.zenoh_config, self.connect.is_empty()) {
                (Some(p), true) => std::fs::read_to_string(p)
                    .ok()
                    .and_then(|t| json5::from_str::<serde_json::Value>(&t).ok())
                    .map(|v| file_endpoints(&v, "connect"))
                    .unwrap_or_default(),
                _ => self.connect.clone(),
            };
            for e in &connect {
                if let Err(why) = probe(e) {
                    tracing::warn!(
                        "nothing answers at {e} ({why}); retrying in the background: is a bridge on that host listening there (`bridge serve --listen {e} ...`, or `supervisor run ... --zenoh {e}`)?"
                    );
                }
            }
        }
        Ok(session)
    }
}

/// A configuration error (an endpoint, a file): a restart would repeat it.
#[derive(Debug)]
pub struct BadConfig(pub String);

impl std::fmt::Display for BadConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for BadConfig {}

/// One plain TCP connection to endpoint `e` (its host's addresses in turn, 1 s each): what
/// the system says when none answers.
fn probe(e: &str) -> std::result::Result<(), String> {
    use std::net::ToSocketAddrs;
    let (host, port) = wire::endpoint::parse(e)?;
    let addrs: Vec<std::net::SocketAddr> = (host.as_str(), port)
        .to_socket_addrs()
        .map_err(|err| format!("{host}: {err}"))?
        .collect();
    let mut last = format!("{host} has no address");
    for a in addrs {
        match std::net::TcpStream::connect_timeout(&a, std::time::Duration::from_secs(1)) {
            Ok(_) => return Ok(()),
            Err(err) => last = format!("{a}: {err}"),
        }
    }
    Err(last)
}

/// The key of a data sample of the iceoryx2 service `service` (its name).
pub fn data_key(service: &str) -> String {
    service.to_string()
}

/// The key of an event of the iceoryx2 service `service`.
pub fn event_key(service: &str) -> String {
    format!("{service}/event")
}

/// The bridges' own keys of a run.
pub mod control {
    use super::*;

    /// Queryable of the exporting bridge: the run's resolved scenario and what it relays.
    pub fn offer(run: RunId) -> String {
        format!("rfs/{}/bridge/offer", run.env_value())
    }
    /// Every run's offer (for a remote bridge that was not told the run).
    pub const ANY_OFFER: &str = "rfs/*/bridge/offer";
    /// Liveliness token of an exporting bridge, by incarnation.
    pub fn host_token(run: RunId, incarnation: u64) -> String {
        format!("rfs/{}/bridge/host/{incarnation:016x}", run.env_value())
    }
    /// Every exporting bridge's token of a run.
    pub fn host_tokens(run: RunId) -> String {
        format!("rfs/{}/bridge/host/*", run.env_value())
    }
    /// Liveliness token of a remote bridge serving `what` (a stage name or "monitor").
    pub fn remote_token(run: RunId, what: &str, incarnation: u64) -> String {
        format!(
            "rfs/{}/bridge/remote/{what}/{incarnation:016x}",
            run.env_value()
        )
    }
    /// Every remote bridge's token serving `what`.
    pub fn remote_tokens(run: RunId, what: &str) -> String {
        format!("rfs/{}/bridge/remote/{what}/*", run.env_value())
    }
    /// Remote -> exporting bridge: the remote stage ended (JSON [`crate::export::Lost`]).
    pub fn lost(run: RunId) -> String {
        format!("rfs/{}/bridge/lost", run.env_value())
    }
    /// Exporting -> remote bridge: the run is over.
    pub fn end(run: RunId) -> String {
        format!("rfs/{}/bridge/end", run.env_value())
    }
    /// The incarnation at the end of a token's key.
    pub fn incarnation_of(key: &str) -> Option<u64> {
        u64::from_str_radix(key.rsplit('/').next()?, 16).ok()
    }
}

/// The attachment of every message: the exporting bridge's incarnation the message belongs to,
/// when it was sent and the iceoryx2 type name of the payload ("event" for an event, "json" for
/// control messages).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Envelope {
    /// The exporting bridge's incarnation (a fresh id per process).
    pub incarnation: u64,
    /// When the sending bridge took the sample out of shared memory (ns since the Unix epoch,
    /// the sender's clock): the receiver measures the relay's latency from it, exactly when both
    /// run on one machine, as closely as their clocks agree otherwise. Informational only.
    pub sent_ns: u64,
    /// The payload's type.
    pub kind: String,
}

/// Now, in ns since the Unix epoch.
pub fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Marks an envelope of this protocol (and its version).
const MAGIC: &[u8; 4] = b"rfb1";
/// Magic, incarnation, send time.
const FIXED: usize = 20;

impl Envelope {
    /// An envelope sent now.
    pub fn new(incarnation: u64, kind: &str) -> Self {
        Self {
            incarnation,
            sent_ns: now_ns(),
            kind: kind.into(),
        }
    }

    /// The attachment bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut v = Vec::with_capacity(FIXED + self.kind.len());
        v.extend_from_slice(MAGIC);
        v.extend_from_slice(&self.incarnation.to_le_bytes());
        v.extend_from_slice(&self.sent_ns.to_le_bytes());
        v.extend_from_slice(self.kind.as_bytes());
        v
    }

    /// Parses attachment bytes; `key` names the message in the error.
    pub fn decode(key: &str, b: Option<&[u8]>) -> Result<Self> {
        let b = b.ok_or_else(|| anyhow!("{key}: a message without the bridge's envelope"))?;
        if b.len() < FIXED || &b[..4] != MAGIC {
            bail!("{key}: not an rfs bridge envelope (another protocol or version)");
        }
        let word = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"));
        let kind = std::str::from_utf8(&b[FIXED..])
            .with_context(|| format!("{key}: the envelope's type is not UTF-8"))?
            .to_string();
        Ok(Self {
            incarnation: word(4),
            sent_ns: word(12),
            kind,
        })
    }
}

/// The kind of an event message.
pub const EVENT_KIND: &str = "event";
/// The kind of a control message.
pub const JSON_KIND: &str = "json";

/// One message received from Zenoh, as the callbacks hand it to the thread that acts on it.
#[derive(Debug)]
pub enum Incoming {
    /// A sample or an event on `key`.
    Msg {
        /// The key expression.
        key: String,
        /// The payload.
        payload: Vec<u8>,
        /// The raw attachment.
        attachment: Option<Vec<u8>>,
    },
    /// A liveliness token appeared (`true`) or went away.
    Token {
        /// The token's key.
        key: String,
        /// Appeared.
        alive: bool,
    },
}

/// Subscribes to `key`, handing every sample to `tx` (callbacks run on Zenoh's threads, in
/// arrival order).
pub fn subscribe(
    s: &zenoh::Session,
    key: &str,
    tx: std::sync::mpsc::Sender<Incoming>,
) -> Result<zenoh::pubsub::Subscriber<()>> {
    s.declare_subscriber(key.to_string())
        .callback(move |sample| {
            let _ = tx.send(Incoming::Msg {
                key: sample.key_expr().as_str().to_string(),
                payload: sample.payload().to_bytes().into_owned(),
                attachment: sample.attachment().map(|a| a.to_bytes().into_owned()),
            });
        })
        .wait()
        .map_err(|e| anyhow!("subscribing to {key}: {e}"))
}

/// Follows the liveliness tokens matching `key` (those alive now included).
pub fn follow_tokens(
    s: &zenoh::Session,
    key: &str,
    tx: std::sync::mpsc::Sender<Incoming>,
) -> Result<zenoh::pubsub::Subscriber<()>> {
    s.liveliness()
        .declare_subscriber(key.to_string())
        .history(true)
        .callback(move |sample| {
            let _ = tx.send(Incoming::Token {
                key: sample.key_expr().as_str().to_string(),
                alive: sample.kind() == zenoh::sample::SampleKind::Put,
            });
        })
        .wait()
        .map_err(|e| anyhow!("following the tokens {key}: {e}"))
}

/// A publisher for `key`: reliable; `block` waits when the link is congested (the pipeline's
/// own topics, which must not lose a sample), otherwise the newest sample is dropped (monitor
/// topics: a slow link never slows the run).
pub fn publisher(
    s: &zenoh::Session,
    key: &str,
    block: bool,
) -> Result<zenoh::pubsub::Publisher<'static>> {
    use zenoh::qos::CongestionControl;
    s.declare_publisher(key.to_string())
        .congestion_control(if block {
            CongestionControl::Block
        } else {
            CongestionControl::Drop
        })
        .wait()
        .map_err(|e| anyhow!("declaring a publisher on {key}: {e}"))
}

/// Puts `payload` with its envelope.
pub fn put(p: &zenoh::pubsub::Publisher<'_>, payload: &[u8], env: &Envelope) -> Result<()> {
    p.put(payload.to_vec())
        .attachment(env.encode())
        .wait()
        .map_err(|e| anyhow!("{}: put: {e}", p.key_expr()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn envelopes_round_trip_and_foreign_ones_are_refused() {
        let e = Envelope::new(0x0123_4567_89ab_cdef, "rfs_swarm::wire::Header::v1");
        assert!(e.sent_ns > 0);
        assert_eq!(Envelope::decode("k", Some(&e.encode())).unwrap(), e);
        let err = Envelope::decode("rfs/x/mixture", None).unwrap_err();
        assert!(err.to_string().contains("rfs/x/mixture"), "{err}");
        let err = Envelope::decode("rfs/x/mixture", Some(b"zzzz12345678")).unwrap_err();
        assert!(err.to_string().contains("another protocol"), "{err}");
        assert!(Envelope::decode("k", Some(b"rfb1")).is_err());
        assert!(Envelope::decode("k", Some(&e.encode()[..19])).is_err());
    }

    #[test]
    fn keys_carry_the_run() {
        let r = RunId(0xabc);
        assert_eq!(
            data_key(&r.service_name(wire::Topic::Mixture)),
            "rfs/0000000000000abc/mixture"
        );
        assert_eq!(
            event_key(&r.service_name(wire::Topic::Mixture)),
            "rfs/0000000000000abc/mixture/event"
        );
        assert_eq!(
            control::incarnation_of(&control::host_token(r, 0xfeed)),
            Some(0xfeed)
        );
    }

    #[test]
    fn the_configuration_turns_scouting_off() {
        let a = NetArgs {
            listen: vec!["tcp/127.0.0.1:0".into()],
            ..NetArgs::default()
        };
        let c = a.config().unwrap();
        for k in ["scouting/multicast/enabled", "scouting/gossip/enabled"] {
            assert_eq!(c.get_json(k).unwrap(), "false", "{k}");
        }
        assert_eq!(c.get_json("connect/endpoints").unwrap(), "[]");
        assert!(NetArgs::default().open().is_err(), "no endpoint is refused");
    }
}
