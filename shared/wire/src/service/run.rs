//! Run ids, the per-run iceoryx2 configuration and the process's node.

use super::*;

/// A run id: names the iceoryx2 prefix and the services of one run (or one test).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RunId(pub u64);

impl RunId {
    /// A fresh id, unique across processes and calls (process id, clock, counter, mixed).
    pub fn unique() -> Self {
        static COUNTER: AtomicU64 = AtomicU64::new(0);
        let nanos = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let mut z = nanos ^ (u64::from(std::process::id()) << 40) ^ n.wrapping_mul(0x9e37_79b9);
        // splitmix64 finaliser
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        Self(z ^ (z >> 31))
    }

    /// Parses the 16-hex-digit form written by [`RunId::env_value`].
    pub fn parse(s: &str) -> Result<Self> {
        u64::from_str_radix(s.trim(), 16)
            .map(Self)
            .map_err(|e| WireError::Name {
                name: s.into(),
                problem: format!("not a hexadecimal run id: {e}"),
            })
    }

    /// The run id handed down in [`RUN_ENV`], `None` when the variable is not set.
    pub fn from_env() -> Result<Option<Self>> {
        match std::env::var(RUN_ENV) {
            Ok(v) => Self::parse(&v).map(Some),
            Err(std::env::VarError::NotPresent) => Ok(None),
            Err(e) => Err(WireError::Name {
                name: RUN_ENV.into(),
                problem: e.to_string(),
            }),
        }
    }

    /// The value to put into [`RUN_ENV`] for a child process.
    pub fn env_value(&self) -> String {
        format!("{:016x}", self.0)
    }

    /// The iceoryx2 `global.prefix` of the run: `rfs_<id>_`, or `rfs_<id>_<domain>_` when
    /// [`DOMAIN_ENV`] names an iceoryx2 domain (see [`domain`]).
    pub fn prefix(&self) -> String {
        match domain() {
            Ok(Some(d)) => format!("rfs_{:016x}_{d}_", self.0),
            // An invalid domain is reported by `config`, which every process calls first.
            _ => format!("rfs_{:016x}_", self.0),
        }
    }

    /// The service name of `topic` in this run: `rfs/<id>/<topic>`.
    pub fn service_name(&self, topic: Topic) -> String {
        format!("rfs/{:016x}/{}", self.0, topic.name())
    }

    /// The iceoryx2 configuration of the run, built in code: defaults plus the run's prefix.
    /// No config file is read (iceoryx2 would look in `./config/iceoryx2.toml` first, which is
    /// this project's scenario folder).
    pub fn config(&self) -> Result<Config> {
        domain()?;
        let mut cfg = Config::default();
        cfg.global.prefix =
            FileName::new(self.prefix().as_bytes()).map_err(|e| WireError::Config {
                problem: format!("prefix {:?}: {e:?}", self.prefix()),
            })?;
        // Dead nodes are removed by the supervisor alone ([`crate::sync::cleanup_dead_nodes`]),
        // which first removes what iceoryx2 0.10's own clean-up would wait on forever: the
        // empty shared-memory segment of a process killed between creating and sizing it.
        // Left on, every node created or dropped and every service opened would clean too.
        cfg.global.node.cleanup_dead_nodes_on_creation = false;
        cfg.global.node.cleanup_dead_nodes_on_destruction = false;
        cfg.global.service.cleanup_dead_nodes_on_open = false;
        Ok(cfg)
    }
}

/// Environment variable naming the iceoryx2 domain of this process's runs: processes with
/// different domains never see each other's services, even with the same run id. Unset (the
/// default) is the one domain of a machine. Two domains on one machine stand in for two hosts
/// (the bridge's tests); on two real hosts nobody needs to set it.
pub const DOMAIN_ENV: &str = "RFS_IOX2_DOMAIN";

/// The iceoryx2 domain from [`DOMAIN_ENV`]: `None` when unset or empty, an error unless it is
/// 1-16 lowercase ASCII letters or digits (it becomes part of file names in `/dev/shm`).
pub fn domain() -> Result<Option<String>> {
    match std::env::var(DOMAIN_ENV) {
        Ok(v) if v.is_empty() => Ok(None),
        Ok(v) => {
            if v.len() <= 16
                && v.bytes()
                    .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit())
            {
                Ok(Some(v))
            } else {
                Err(WireError::Config {
                    problem: format!(
                        "{DOMAIN_ENV}={v:?}: a domain is 1-16 lowercase letters or digits"
                    ),
                })
            }
        }
        Err(std::env::VarError::NotPresent) => Ok(None),
        Err(e) => Err(WireError::Config {
            problem: format!("{DOMAIN_ENV}: {e}"),
        }),
    }
}

/// Node name of the supervisor (what stages look for in the node list).
pub const SUPERVISOR_NODE: &str = "supervisor";
/// Node name of a bridge that relays a run to and from another host: where the supervisor is
/// elsewhere, stages and monitors take it for their run's supervisor.
pub const BRIDGE_NODE: &str = "bridge";
/// The node name of every monitor (read-only).
pub const MONITOR_NODE: &str = "monitor";

/// Creates this process's node for the run, named `name` (e.g. "supervisor", "filter"; the
/// name is what [`crate::list_nodes`] reports). SIGINT/SIGTERM are caught and surface as
/// [`crate::Wake::Interrupted`]/[`crate::Wake::Terminated`] from waits.
pub fn create_node(cfg: &Config, name: &str) -> Result<Node<Svc>> {
    crate::signals::install();
    let node_name = NodeName::new(name).map_err(|e| WireError::Name {
        name: name.into(),
        problem: format!("{e:?}"),
    })?;
    NodeBuilder::new()
        .name(&node_name)
        .config(cfg)
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Svc>()
        .map_err(|e| WireError::Node {
            node: name.into(),
            problem: format!("{e:?}"),
        })
}
