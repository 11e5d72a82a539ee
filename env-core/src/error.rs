//! Typed errors of the simulation core.
//!
//! Every user-input path returns one of these instead of panicking; the Python bindings map
//! each variant to an exception class under `aifm.AifmError`.

use thiserror::Error;

/// A configuration or parameter value that cannot be used.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ConfigError {
    /// A numeric field outside its valid range (or not finite).
    #[error("{field} = {value} is out of range: expected a finite value in [{lo}, {hi}]")]
    OutOfRange {
        /// Dotted path of the field, e.g. `wing.beta0`.
        field: String,
        /// The offending value.
        value: f64,
        /// Smallest valid value.
        lo: f64,
        /// Largest valid value.
        hi: f64,
    },
    /// A combination of fields that is invalid.
    #[error("{field}: {message}")]
    Invalid {
        /// Dotted path of the field or group.
        field: String,
        /// What is wrong and what would be valid.
        message: String,
    },
    /// The document could not be parsed (syntax, unknown or mistyped key).
    #[error("invalid configuration: {0}")]
    Parse(String),
    /// The file could not be read.
    #[error("cannot read parameter file {0}")]
    Io(String),
    /// An unknown preset name.
    #[error("unknown preset {0:?}: expected \"paper\" or \"free_flight\"")]
    UnknownPreset(String),
}

/// Check that `value` is finite and in `[lo, hi]`. The field name is formatted only on error
/// (pass `format_args!` for indexed names): validation runs at every randomised reset, which
/// must not allocate.
pub(crate) fn check(
    field: impl std::fmt::Display,
    value: f64,
    lo: f64,
    hi: f64,
) -> Result<(), ConfigError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange { field: field.to_string(), value, lo, hi })
    }
}

/// [`check`] for a count (steps, a version number): `value` in `[lo, hi]`, reported in the same
/// [`ConfigError::OutOfRange`] form.
pub(crate) fn check_count(
    field: &str,
    value: usize,
    lo: usize,
    hi: usize,
) -> Result<(), ConfigError> {
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange {
            field: field.to_string(),
            value: value as f64,
            lo: lo as f64,
            hi: hi as f64,
        })
    }
}
