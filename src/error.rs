//! The crate's error type. Every message names the file, camera, frame or field at fault.
//!
//! # Example
//!
//! ```
//! use gcpose::{Error, Result};
//!
//! fn focal(x: f64) -> Result<f64> {
//!     if x > 0.0 { Ok(x) } else { Err(Error::Invalid(format!("focal {x} px: not positive"))) }
//! }
//! assert!(matches!(focal(-1.0), Err(Error::Invalid(m)) if m.contains("-1")));
//! let e = Error::parse("cam0.json", "frame 3: no people");
//! assert_eq!(e.to_string(), "cam0.json: frame 3: no people");
//! let e = Error::io("missing/", std::io::Error::from(std::io::ErrorKind::NotFound));
//! assert!(matches!(&e, Error::Io { path, .. } if path.ends_with("missing")));
//! assert!(std::error::Error::source(&e).is_some());
//! ```

use std::path::PathBuf;

/// Errors returned by gcpose. Bad input is always an `Err` whose message names where the
/// problem is; "not enough data" for an estimator is reported in that estimator's report.
///
/// Example: [the module's](crate::error#example).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file or folder could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A file was read but its content is malformed.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the field, camera or frame.
        message: String,
    },
    /// Inputs that are individually valid but do not fit together (counts, shapes, names).
    #[error("{0}")]
    Invalid(String),
    /// The data cannot determine what was asked (too few views, too few points, static scene).
    #[error("degenerate data: {0}")]
    Degenerate(String),
}

/// Shorthand for `Result<T, gcpose::Error>`.
///
/// Example: [the module's](crate::error#example).
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// An I/O error on `path`.
    ///
    /// Example: [the module's](crate::error#example).
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// A parse error in `path`.
    ///
    /// Example: [the module's](crate::error#example).
    pub fn parse(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::Parse {
            path: path.into(),
            message: message.into(),
        }
    }
}
