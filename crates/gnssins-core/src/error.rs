//! Typed errors of the core. The Python glue turns them into exceptions at the edge.

use thiserror::Error;

/// Everything the core can refuse.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CoreError {
    /// A record that must hold data holds none (or too little).
    #[error("{name}: needs at least {min} samples, got {found}")]
    TooShort {
        /// Which input.
        name: &'static str,
        /// Minimum number of samples.
        min: usize,
        /// Number of samples found.
        found: usize,
    },
    /// A flat array whose length does not fit the expected row width.
    #[error("{name}: expected rows of {columns} values, got a flat length of {found}")]
    BadShape {
        /// Which input.
        name: &'static str,
        /// Expected number of columns.
        columns: usize,
        /// Length found.
        found: usize,
    },
    /// A NaN or infinite value.
    #[error("{name}: non-finite value at index {index} ({field})")]
    NonFinite {
        /// Which input.
        name: &'static str,
        /// Row (sample) index.
        index: usize,
        /// Which field of the row.
        field: &'static str,
    },
    /// Time stamps must increase strictly.
    #[error("{name}: time does not increase at index {index} ({previous} s followed by {current} s)")]
    NonIncreasingTime {
        /// Which input.
        name: &'static str,
        /// Index of the offending sample.
        index: usize,
        /// Time of the sample before it.
        previous: f64,
        /// Its time.
        current: f64,
    },
    /// The initial state does not sit on the record's first (forward) or last (backward) epoch.
    #[error("initial state time {state_time} s does not match the IMU epoch {imu_time} s")]
    InitialTimeMismatch {
        /// Time of the initial state.
        state_time: f64,
        /// Time of the IMU epoch it must match.
        imu_time: f64,
    },
    /// A parameter outside its valid range.
    #[error("{name}: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// Why it is refused.
        reason: String,
    },
    /// Writing a product failed (reported by the caller's sink).
    #[error("{0}")]
    Output(String),
    /// A fault of gnssins itself (a panic in a thread of the core), not of the input.
    #[error("internal error: {0}")]
    Internal(String),
}
