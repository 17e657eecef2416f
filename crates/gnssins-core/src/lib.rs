//! # gnssins-core
//!
//! The numerical core of gnssins: WGS84 earth model, attitude parameterisations,
//! strapdown mechanization in the local-level NED frame, and a flight simulator whose
//! truth is exact. Pure Rust on fixed-size nalgebra types: no Python, no printing, and no
//! I/O but the smoother's anonymous temporary file ([`spill`]).
//!
//! ## Conventions
//!
//! * Frames: `i` inertial, `e` earth-fixed (WGS84 ECEF), `n` local level
//!   North-East-Down, `b` body Forward-Right-Down.
//! * A vector quantity in frame `a` is `name_a` (`v_n`, `f_b`); a rotation that maps
//!   frame `b` to frame `a` is `c_ab` / `q_ab`, so that `x_a = c_ab * x_b`; the rate of
//!   frame `b` relative to `a`, resolved in `c`, is `omega_ab_c`.
//! * SI without exception: rad, m, m/s, s — latitude and longitude too.
//! * Time: GPS seconds (of week or continuous). An IMU sample's increments cover the
//!   interval that ends at its time stamp.
#![deny(missing_docs)]
// Range checks are written `!(x > 0.0)` on purpose: unlike `x <= 0.0` they also refuse NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

/// Calls `f::<N>(args)` with the const `N` equal to the run-time size of the state vector
/// `dim` (one of [`error_model::CAPACITIES`]: a layout's
/// [`error_model::StateLayout::capacity`]), or returns the error for any other number.
macro_rules! with_states {
    ($dim:expr, $f:ident($($arg:expr),* $(,)?)) => {
        match $dim {
            9 => $f::<9>($($arg),*),
            12 => $f::<12>($($arg),*),
            15 => $f::<15>($($arg),*),
            18 => $f::<18>($($arg),*),
            21 => $f::<21>($($arg),*),
            24 => $f::<24>($($arg),*),
            27 => $f::<27>($($arg),*),
            30 => $f::<30>($($arg),*),
            33 => $f::<33>($($arg),*),
            36 => $f::<36>($($arg),*),
            d => Err($crate::CoreError::InvalidParameter {
                name: "states",
                reason: format!("{d} error states are not supported"),
            }),
        }
    };
}

pub mod alignment;
pub mod allan;
pub mod attitude;
pub mod blocks;
pub mod earth;
pub mod error;
pub mod error_model;
pub mod filter;
pub mod geometry;
pub mod gnss;
pub mod imu;
pub mod kalman;
pub mod measurements;
pub mod mechanization;
pub mod motion;
pub mod pipeline;
pub mod sbet;
pub mod sensor;
pub mod sim;
pub mod smoother;
pub mod spill;

pub use error::CoreError;
