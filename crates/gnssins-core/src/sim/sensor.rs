//! IMU sensor error model applied to exact increments.
//!
//! Per axis, for the gyro (and in the same way for the accelerometer):
//!
//! `dtheta_meas = (1 + s) dtheta_true + (b_0 + d_k) dt + n_k`
//!
//! * `s` scale-factor error, `b_0` turn-on bias: constant, drawn once, N(0, sd^2);
//! * `d_k` first-order Gauss-Markov bias (the paper's eq. 5, `d' = -beta d + w`),
//!   stationary with variance `sigma^2`: `d_k = exp(-beta dt) d_{k-1} + w_k` with
//!   `var(w_k) = sigma^2 (1 - exp(-2 beta dt))` (Gelb 1974, Table 3.8-1),
//!   held constant over each sample interval;
//! * `n_k` white noise of the increment, N(0, N^2 dt), with `N` the angle (velocity)
//!   random walk in rad/sqrt(s) (m/s/sqrt(s)).
//!
//! Two streams of one ChaCha8 generator seeded by the user's seed make the record
//! reproducible: stream 1 for the constants, stream 2 for the time series.

use crate::imu::ImuSample;
use crate::CoreError;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Stream of the seeded generator used for the constant errors.
pub const STREAM_CONSTANTS: u64 = 1;
/// Stream used for the Gauss-Markov processes and white noise.
pub const STREAM_SERIES: u64 = 2;

/// Error parameters of one sensor triad, SI units (rad for gyros, m/s for accelerometers).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TriadErrors {
    /// Standard deviation of the turn-on bias (rad/s or m/s^2).
    pub bias_sd: f64,
    /// Gauss-Markov inverse correlation time beta (1/s).
    pub gm_beta: f64,
    /// Gauss-Markov steady-state variance sigma^2 ((rad/s)^2 or (m/s^2)^2).
    pub gm_sigma2: f64,
    /// Random walk of the increments (rad/sqrt(s) or m/s/sqrt(s)).
    pub random_walk: f64,
    /// Standard deviation of the scale-factor error (dimensionless).
    pub scale_sd: f64,
}

impl TriadErrors {
    fn validate(&self, name: &'static str) -> Result<(), CoreError> {
        let all = [
            self.bias_sd,
            self.gm_beta,
            self.gm_sigma2,
            self.random_walk,
            self.scale_sd,
        ];
        if all.iter().any(|x| !x.is_finite() || *x < 0.0) {
            return Err(CoreError::InvalidParameter {
                name,
                reason: "error parameters must be finite and non-negative".into(),
            });
        }
        Ok(())
    }
}

/// Errors of both triads.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorErrors {
    /// Gyro triad.
    pub gyro: TriadErrors,
    /// Accelerometer triad.
    pub accel: TriadErrors,
}

/// The errors actually drawn: what a filter should estimate.
#[derive(Debug, Clone, Default)]
pub struct SensorErrorTruth {
    /// Turn-on gyro bias (rad/s).
    pub gyro_bias_b: Vector3<f64>,
    /// Turn-on accelerometer bias (m/s^2).
    pub accel_bias_b: Vector3<f64>,
    /// Gyro scale-factor errors.
    pub gyro_scale: Vector3<f64>,
    /// Accelerometer scale-factor errors.
    pub accel_scale: Vector3<f64>,
    /// Total gyro drift (turn-on + Gauss-Markov) over each sample interval (rad/s).
    pub gyro_drift_series: Vec<Vector3<f64>>,
    /// Total accelerometer bias over each sample interval (m/s^2).
    pub accel_bias_series: Vec<Vector3<f64>>,
}

fn normal3(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    Vector3::new(
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
    )
}

/// Corrupts exact increments in place with the error model of the module docs and
/// returns the errors drawn. The first sample's interval is taken equal to the second's.
pub fn apply_sensor_errors(
    imu: &mut [ImuSample],
    errors: &SensorErrors,
    seed: u64,
) -> Result<SensorErrorTruth, CoreError> {
    errors.gyro.validate("gyro errors")?;
    errors.accel.validate("accel errors")?;
    if imu.len() < 2 {
        return Err(CoreError::TooShort {
            name: "imu",
            min: 2,
            found: imu.len(),
        });
    }
    let mut rng_c = ChaCha8Rng::seed_from_u64(seed);
    rng_c.set_stream(STREAM_CONSTANTS);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(STREAM_SERIES);
    let (g, a) = (&errors.gyro, &errors.accel);
    let mut truth = SensorErrorTruth {
        gyro_bias_b: normal3(&mut rng_c) * g.bias_sd,
        accel_bias_b: normal3(&mut rng_c) * a.bias_sd,
        gyro_scale: normal3(&mut rng_c) * g.scale_sd,
        accel_scale: normal3(&mut rng_c) * a.scale_sd,
        gyro_drift_series: Vec::with_capacity(imu.len()),
        accel_bias_series: Vec::with_capacity(imu.len()),
    };
    // Stationary start of the Gauss-Markov processes.
    let mut gm_g = normal3(&mut rng) * g.gm_sigma2.sqrt();
    let mut gm_a = normal3(&mut rng) * a.gm_sigma2.sqrt();
    let first_dt = imu[1].time - imu[0].time;
    let mut prev_time = imu[0].time - first_dt;
    let mut last_dt = f64::NAN;
    let (mut phi_g, mut q_g, mut phi_a, mut q_a) = (0.0, 0.0, 0.0, 0.0);
    for s in imu.iter_mut() {
        let dt = s.time - prev_time;
        prev_time = s.time;
        if dt != last_dt {
            phi_g = (-g.gm_beta * dt).exp();
            q_g = (g.gm_sigma2 * (1.0 - phi_g * phi_g)).sqrt();
            phi_a = (-a.gm_beta * dt).exp();
            q_a = (a.gm_sigma2 * (1.0 - phi_a * phi_a)).sqrt();
            last_dt = dt;
        }
        gm_g = gm_g * phi_g + normal3(&mut rng) * q_g;
        gm_a = gm_a * phi_a + normal3(&mut rng) * q_a;
        let drift = truth.gyro_bias_b + gm_g;
        let bias = truth.accel_bias_b + gm_a;
        let sq = dt.sqrt();
        s.dtheta_b +=
            s.dtheta_b.component_mul(&truth.gyro_scale) + drift * dt + normal3(&mut rng) * (g.random_walk * sq);
        s.dv_b += s.dv_b.component_mul(&truth.accel_scale) + bias * dt + normal3(&mut rng) * (a.random_walk * sq);
        truth.gyro_drift_series.push(drift);
        truth.accel_bias_series.push(bias);
    }
    Ok(truth)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn zero_record(n: usize, dt: f64) -> Vec<ImuSample> {
        (0..n)
            .map(|k| ImuSample {
                time: k as f64 * dt,
                dtheta_b: Vector3::zeros(),
                dv_b: Vector3::zeros(),
            })
            .collect()
    }

    #[test]
    fn white_noise_has_the_configured_random_walk() {
        let dt = 0.01;
        let mut imu = zero_record(100_000, dt);
        let errors = SensorErrors {
            gyro: TriadErrors {
                random_walk: 1e-4,
                ..Default::default()
            },
            accel: TriadErrors {
                random_walk: 2e-3,
                ..Default::default()
            },
        };
        apply_sensor_errors(&mut imu, &errors, 7).unwrap();
        let var_g: f64 = imu.iter().map(|s| s.dtheta_b.x.powi(2)).sum::<f64>() / imu.len() as f64;
        let var_a: f64 = imu.iter().map(|s| s.dv_b.z.powi(2)).sum::<f64>() / imu.len() as f64;
        assert!((var_g.sqrt() / (1e-4 * dt.sqrt()) - 1.0).abs() < 0.02);
        assert!((var_a.sqrt() / (2e-3 * dt.sqrt()) - 1.0).abs() < 0.02);
    }

    #[test]
    fn gauss_markov_is_stationary_with_its_variance_and_correlation() {
        let dt = 1.0;
        let beta = 1.0 / 50.0;
        let sigma2 = 4e-8;
        let mut imu = zero_record(400_000, dt);
        let errors = SensorErrors {
            accel: TriadErrors {
                gm_beta: beta,
                gm_sigma2: sigma2,
                ..Default::default()
            },
            ..Default::default()
        };
        let t = apply_sensor_errors(&mut imu, &errors, 3).unwrap();
        let x: Vec<f64> = t.accel_bias_series.iter().map(|b| b.y).collect();
        let n = x.len() as f64;
        let var = x.iter().map(|v| v * v).sum::<f64>() / n;
        assert!((var / sigma2 - 1.0).abs() < 0.05, "var ratio {}", var / sigma2);
        // Autocorrelation at lag 1 / beta is exp(-1).
        let lag = 50;
        let c: f64 = x.windows(lag + 1).map(|w| w[0] * w[lag]).sum::<f64>() / (n - lag as f64);
        assert!((c / var - (-1f64).exp()).abs() < 0.05);
        // The increments carry exactly the bias times dt.
        assert_eq!(imu[10].dv_b.y, x[10] * dt);
    }

    #[test]
    fn same_seed_same_record() {
        let errors = SensorErrors {
            gyro: TriadErrors {
                bias_sd: 1e-6,
                random_walk: 1e-6,
                ..Default::default()
            },
            ..Default::default()
        };
        let (mut a, mut b, mut c) = (zero_record(10, 0.1), zero_record(10, 0.1), zero_record(10, 0.1));
        apply_sensor_errors(&mut a, &errors, 1).unwrap();
        apply_sensor_errors(&mut b, &errors, 1).unwrap();
        apply_sensor_errors(&mut c, &errors, 2).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn negative_parameters_are_refused() {
        let errors = SensorErrors {
            gyro: TriadErrors {
                bias_sd: -1.0,
                ..Default::default()
            },
            ..Default::default()
        };
        assert!(apply_sensor_errors(&mut zero_record(3, 0.1), &errors, 1).is_err());
    }
}
