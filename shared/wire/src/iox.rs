//! The iceoryx2 types the services name: only `wire` depends on iceoryx2, so its version and
//! its flavour ([`Svc`]) are chosen in one place, and the supervisor, the monitor and the bridge
//! name these.

use crate::error::{Result, WireError};
use crate::service::Svc;

/// iceoryx2's configuration (a run's domain, its directories).
pub use iceoryx2::config::Config;
/// The marker of a type that can be sent through shared memory (and its type name).
pub use iceoryx2::prelude::ZeroCopySend;

/// A process's node: it owns the ports it creates.
pub type Node = iceoryx2::prelude::Node<Svc>;
/// The receiving side of an event service.
pub type Listener = iceoryx2::port::listener::Listener<Svc>;
/// The sending side of an event service.
pub type Notifier = iceoryx2::port::notifier::Notifier<Svc>;

/// The iceoryx2 config in the file `path`.
pub fn config_from_file(path: &std::path::Path) -> Result<Config> {
    use iceoryx2::prelude::{FilePath, SemanticString};
    let problem = |e: String| WireError::Config {
        problem: format!("{}: {e}", path.display()),
    };
    let file = FilePath::new(path.as_os_str().as_encoded_bytes())
        .map_err(|e| problem(format!("not a valid file path ({e:?})")))?;
    Config::from_file(&file).map_err(|e| problem(format!("{e:?}")))
}
