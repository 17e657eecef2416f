//! Accelerometer bias block: `f_meas = f + b`, `b` a first-order Gauss-Markov process.

use super::{ErrorBlock, GaussMarkov, ImuCorrection};
use crate::error_model::{BlockKind, Nominal, VEL};
use nalgebra::{SMatrix, Vector3};

/// Accelerometer biases (m/s^2), body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelBias(pub GaussMarkov);

impl ErrorBlock for AccelBias {
    fn name(&self) -> &'static str {
        "accel_bias"
    }
    fn kind(&self) -> BlockKind {
        BlockKind::AccelBias
    }
    fn coupling(&self, nom: &Nominal) -> SMatrix<f64, 9, 3> {
        // The remaining bias enters the velocity error rotated into n: d(dv)/dt += c_nb b.
        let mut c = SMatrix::<f64, 9, 3>::zeros();
        c.fixed_view_mut::<3, 3>(VEL, 0).copy_from(&nom.c_nb);
        c
    }
    fn model(&self) -> &GaussMarkov {
        &self.0
    }
    fn feed_back(&self, dx: &Vector3<f64>, corr: &mut ImuCorrection) {
        corr.accel_bias += dx;
    }
}
