//! iceoryx2's own log messages, sent through `tracing` so that `RUST_LOG` governs them and they
//! have the format of every other line. They carry the target `iceoryx2` (for example
//! `RUST_LOG=info,iceoryx2=debug`) and iceoryx2's origin of the message as the field `origin`.

use iceoryx2::prelude::LogLevel;
use tracing::level_filters::LevelFilter;

/// The target of iceoryx2's messages.
pub const TARGET: &str = "iceoryx2";

/// The directive that every process adds to its default filter (when `RUST_LOG` is unset):
/// iceoryx2's warnings are about its internals (a missing config file, a retried clean-up) and
/// the errors a user must see are reported by our own code, naming the stage or topic.
pub const DEFAULT_DIRECTIVE: &str = "iceoryx2=error";

/// A message iceoryx2 gives on every start without a config file: it builds its configuration
/// in code (see [`crate::RunId::config`]), so this is not a warning here.
const NO_CONFIG_FILE: &str = "No config file was loaded";

struct ToTracing;

impl iceoryx2_log::Log for ToTracing {
    fn log(&self, level: LogLevel, origin: std::fmt::Arguments, message: std::fmt::Arguments) {
        let level = match level {
            LogLevel::Warn if message.to_string().contains(NO_CONFIG_FILE) => LogLevel::Debug,
            l => l,
        };
        match level {
            LogLevel::Trace => tracing::trace!(target: TARGET, %origin, "{message}"),
            LogLevel::Debug => tracing::debug!(target: TARGET, %origin, "{message}"),
            LogLevel::Info => tracing::info!(target: TARGET, %origin, "{message}"),
            LogLevel::Warn => tracing::warn!(target: TARGET, %origin, "{message}"),
            LogLevel::Error | LogLevel::Fatal => {
                tracing::error!(target: TARGET, %origin, "{message}")
            }
        }
    }
}

static LOGGER: ToTracing = ToTracing;

/// The iceoryx2 level that lets through every message tracing could record (tracing's own
/// filter then decides by target): formatting is skipped for what no filter wants.
fn level_for(max: LevelFilter) -> LogLevel {
    if max >= LevelFilter::TRACE {
        LogLevel::Trace
    } else if max >= LevelFilter::DEBUG {
        LogLevel::Debug
    } else if max >= LevelFilter::INFO {
        LogLevel::Info
    } else if max >= LevelFilter::WARN {
        LogLevel::Warn
    } else if max >= LevelFilter::ERROR {
        LogLevel::Error
    } else {
        LogLevel::Fatal
    }
}

/// Sends iceoryx2's messages through `tracing`. Call it once, after the tracing subscriber is
/// installed and before the first iceoryx2 call (iceoryx2 keeps the first logger it is given).
/// Calling it again only updates the level.
pub fn iceoryx_logs_to_tracing() {
    iceoryx2::prelude::set_logger(&LOGGER);
    iceoryx2::prelude::set_log_level(level_for(LevelFilter::current()));
}

/// `filter` (a `RUST_LOG` default such as `info`) with [`DEFAULT_DIRECTIVE`] added.
pub fn default_filter(filter: &str) -> String {
    if filter.is_empty() {
        DEFAULT_DIRECTIVE.to_string()
    } else {
        format!("{filter},{DEFAULT_DIRECTIVE}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_let_through_what_tracing_records() {
        assert_eq!(level_for(LevelFilter::OFF), LogLevel::Fatal);
        assert_eq!(level_for(LevelFilter::ERROR), LogLevel::Error);
        assert_eq!(level_for(LevelFilter::WARN), LogLevel::Warn);
        assert_eq!(level_for(LevelFilter::DEBUG), LogLevel::Debug);
        assert_eq!(level_for(LevelFilter::TRACE), LogLevel::Trace);
        assert_eq!(default_filter("warn"), "warn,iceoryx2=error");
        assert_eq!(default_filter(""), "iceoryx2=error");
    }
}
