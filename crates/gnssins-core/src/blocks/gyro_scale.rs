//! Gyro scale-factor block: `omega_meas = (1 + s) omega`, `s` a Gauss-Markov process
//! (a random constant with `beta = 0`).

use super::{ErrorBlock, GaussMarkov, ImuCorrection};
use crate::error_model::{BlockKind, Nominal, ATT};
use nalgebra::{Matrix3, SMatrix, Vector3};

/// Gyro scale-factor errors (dimensionless), per body axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GyroScale(pub GaussMarkov);

impl ErrorBlock for GyroScale {
    fn name(&self) -> &'static str {
        "gyro_scale"
    }
    fn kind(&self) -> BlockKind {
        BlockKind::GyroScale
    }
    fn coupling(&self, nom: &Nominal) -> SMatrix<f64, 9, 3> {
        // d(eps)/dt += -c_nb diag(omega_ib_b) s.
        let mut c = SMatrix::<f64, 9, 3>::zeros();
        c.fixed_view_mut::<3, 3>(ATT, 0)
            .copy_from(&(-(nom.c_nb * Matrix3::from_diagonal(&nom.omega_ib_b))));
        c
    }
    fn model(&self) -> &GaussMarkov {
        &self.0
    }
    fn feed_back(&self, dx: &Vector3<f64>, corr: &mut ImuCorrection) {
        corr.gyro_scale += dx;
    }
}
