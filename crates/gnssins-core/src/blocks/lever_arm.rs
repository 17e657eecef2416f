//! Antenna lever-arm block: the error of the configured lever arm from the IMU centre to
//! the GNSS antenna, body frame (m), a random constant (`beta = 0`, no driving noise).
//!
//! Unlike the sensor blocks it does not enter the strapdown errors (its coupling into
//! position, velocity and attitude is zero); only the GNSS measurements see it
//! ([`crate::measurements::gnss_position`], [`crate::measurements::gnss_velocity`]). The
//! state is what remains after the current estimate, `x = l_true - l_est`; a feedback
//! adds it to [`ImuCorrection::lever_arm`], which the filter adds to the configured lever
//! arm (Groves 2013, Ch. 14: lever-arm calibration in loosely coupled integration). It
//! is observable through changes of attitude: in straight and level motion a horizontal
//! lever arm cannot be told from a position offset, and the vertical one needs roll or
//! pitch.

use super::{ErrorBlock, GaussMarkov, ImuCorrection};
use crate::error_model::BlockKind;
use nalgebra::Vector3;

/// Antenna lever-arm errors (m), per body axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeverArm(pub GaussMarkov);

impl LeverArm {
    /// A random constant with standard deviation `sd_m` (m) per axis.
    pub fn with_sd(sd_m: f64) -> Self {
        Self(GaussMarkov {
            beta: 0.0,
            sigma2: 0.0,
            turn_on_sd: sd_m,
        })
    }
}

impl ErrorBlock for LeverArm {
    fn name(&self) -> &'static str {
        "lever_arm"
    }
    fn kind(&self) -> BlockKind {
        BlockKind::LeverArm
    }
    fn model(&self) -> &GaussMarkov {
        &self.0
    }
    fn feed_back(&self, dx: &Vector3<f64>, corr: &mut ImuCorrection) {
        corr.lever_arm += dx;
    }
}
