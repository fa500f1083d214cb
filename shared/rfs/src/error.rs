//! The one error type of the `rfs` crate.

use thiserror::Error;

/// Everything that can go wrong in the algorithms and their inputs. Each variant names the problem.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum RfsError {
    /// A covariance matrix is not symmetric positive definite.
    #[error("{what}: covariance is not symmetric positive definite")]
    NotSpd { what: String },
    /// Two things that must agree in size do not.
    #[error("{what}: dimension mismatch (expected {expected}, got {got})")]
    Dimension {
        what: String,
        expected: usize,
        got: usize,
    },
    /// A value is NaN or infinite.
    #[error("{what}: value is not finite")]
    NotFinite { what: String },
    /// A parameter is outside its allowed range.
    #[error("{what}: {problem}")]
    Invalid { what: String, problem: String },
    /// More elements than a fixed capacity holds.
    #[error("{what}: {got} exceeds the capacity of {capacity}")]
    Capacity {
        what: String,
        got: usize,
        capacity: usize,
    },
    /// A scenario file could not be read or understood.
    #[error("{file}: {key}: {problem}")]
    Scenario {
        file: String,
        key: String,
        problem: String,
    },
    /// A stop was requested (SIGINT, SIGTERM) while `what` ran; see [`crate::stop`].
    #[error("{what}: stopped")]
    Stopped { what: String },
    /// An input or output file problem.
    #[error("{path}: {problem}")]
    Io { path: String, problem: String },
}

impl RfsError {
    /// Shorthand for [`RfsError::Io`]: `e` reading or writing `path`.
    pub fn io(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        RfsError::Io {
            path: path.display().to_string(),
            problem: e.to_string(),
        }
    }

    /// Shorthand for [`RfsError::Invalid`].
    pub fn invalid(what: impl Into<String>, problem: impl Into<String>) -> Self {
        RfsError::Invalid {
            what: what.into(),
            problem: problem.into(),
        }
    }

    /// Shorthand for [`RfsError::Dimension`].
    pub fn dimension(what: impl Into<String>, expected: usize, got: usize) -> Self {
        RfsError::Dimension {
            what: what.into(),
            expected,
            got,
        }
    }
}

/// A problem with one value, line or argument, in words, for its caller to place: the caller
/// wraps it in an [`RfsError`] (or a scenario key's error) that names the file and line, the key
/// or the argument. What the parsers of single items (a JSON line, a points file's line, a matrix
/// spec, a scan's time) return.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("{0}")]
pub struct Problem(pub String);

impl From<String> for Problem {
    fn from(s: String) -> Self {
        Problem(s)
    }
}

impl From<&str> for Problem {
    fn from(s: &str) -> Self {
        Problem(s.to_string())
    }
}

impl From<Problem> for String {
    fn from(p: Problem) -> Self {
        p.0
    }
}

/// `Problem(format!(...))`.
macro_rules! problem {
    ($($arg:tt)*) => {
        $crate::error::Problem(format!($($arg)*))
    };
}
pub(crate) use problem;

/// Result alias of the crate.
pub type Result<T> = std::result::Result<T, RfsError>;

/// Checks that every value is finite, naming `what` otherwise.
pub fn ensure_finite(what: &str, values: &[f64]) -> Result<()> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(RfsError::NotFinite { what: what.into() })
    }
}
