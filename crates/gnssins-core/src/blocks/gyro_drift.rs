//! Gyro drift block: `omega_meas = omega + d`, `d` a first-order Gauss-Markov process.

use super::{ErrorBlock, GaussMarkov, ImuCorrection};
use crate::error_model::{BlockKind, Nominal, ATT};
use nalgebra::{SMatrix, Vector3};

/// Gyro drifts (rad/s), body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GyroDrift(pub GaussMarkov);

impl ErrorBlock for GyroDrift {
    fn name(&self) -> &'static str {
        "gyro_drift"
    }
    fn kind(&self) -> BlockKind {
        BlockKind::GyroDrift
    }
    fn coupling(&self, nom: &Nominal) -> SMatrix<f64, 9, 3> {
        // With c_est = (I - [eps x]) c_true, a remaining drift turns the attitude error:
        // d(eps)/dt += -c_nb d.
        let mut c = SMatrix::<f64, 9, 3>::zeros();
        c.fixed_view_mut::<3, 3>(ATT, 0).copy_from(&(-nom.c_nb));
        c
    }
    fn model(&self) -> &GaussMarkov {
        &self.0
    }
    fn feed_back(&self, dx: &Vector3<f64>, corr: &mut ImuCorrection) {
        corr.gyro_drift += dx;
    }
}
