//! Aiding measurements, one file each. Every one returns its linearized model
//! `(z, H, R)` (see [`crate::kalman`]) for the error state of a
//! [`StateLayout`](crate::error_model::StateLayout): a new
//! aiding source is a new file, not an edit of the filter.
//!
//! `z` is always *predicted minus measured*, so that `z = H x + v` with `x` the error
//! state (estimate minus truth).

pub mod gnss_position;
pub mod gnss_velocity;
pub mod heading;
pub mod nhc;
pub mod zaru;
pub mod zupt;

pub use gnss_position::GnssPosition;
pub use gnss_velocity::GnssVelocity;
pub use heading::Heading;

#[cfg(test)]
mod tests;
