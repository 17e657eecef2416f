//! IMU samples: angular and velocity increments over the interval ending at the time stamp.

use crate::CoreError;
use nalgebra::Vector3;

/// Number of values in one IMU row: time, `dtheta_b` (3), `dv_b` (3) — the KF-GINS order.
pub const IMU_ROW_LEN: usize = 7;

/// One IMU sample: the increments over `(t_previous, time]` in the body frame. Laid out
/// as the 7 values of a row (`repr(C)`), so that a row-major `(n, 7)` array can be used as
/// samples without a copy ([`samples_view`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ImuSample {
    /// End of the sample interval (s, GPS time).
    pub time: f64,
    /// Angular increment `integral of omega_ib_b dt` (rad).
    pub dtheta_b: Vector3<f64>,
    /// Velocity increment `integral of f_b dt` (m/s).
    pub dv_b: Vector3<f64>,
}

impl ImuSample {
    /// The sample as a row in the KF-GINS order `[t, dtheta x y z, dv x y z]`.
    pub fn to_row(&self) -> [f64; IMU_ROW_LEN] {
        [
            self.time,
            self.dtheta_b.x,
            self.dtheta_b.y,
            self.dtheta_b.z,
            self.dv_b.x,
            self.dv_b.y,
            self.dv_b.z,
        ]
    }
}

const ROW_FIELDS: [&str; IMU_ROW_LEN] = ["time", "dtheta_x", "dtheta_y", "dtheta_z", "dv_x", "dv_y", "dv_z"];

/// Checks a flat row-major `(n, 7)` array `[t, dtheta xyz, dv xyz]` and turns it into
/// samples: every value finite, time strictly increasing.
///
/// # Errors
/// As [`samples_view`].
pub fn samples_from_rows(rows: &[f64]) -> Result<Vec<ImuSample>, CoreError> {
    samples_view(rows).map(<[ImuSample]>::to_vec)
}

/// The samples of a flat row-major `(n, 7)` array, checked as [`samples_from_rows`] does,
/// without copying them.
///
/// # Errors
/// [`CoreError::BadShape`], [`CoreError::NonFinite`] or [`CoreError::NonIncreasingTime`]
/// naming the first offending row.
pub fn samples_view(rows: &[f64]) -> Result<&[ImuSample], CoreError> {
    if rows.len() % IMU_ROW_LEN != 0 {
        return Err(CoreError::BadShape {
            name: "imu",
            columns: IMU_ROW_LEN,
            found: rows.len(),
        });
    }
    for (index, r) in rows.chunks_exact(IMU_ROW_LEN).enumerate() {
        if let Some(k) = r.iter().position(|x| !x.is_finite()) {
            return Err(CoreError::NonFinite {
                name: "imu",
                index,
                field: ROW_FIELDS[k],
            });
        }
        if index > 0 {
            let prev = rows[(index - 1) * IMU_ROW_LEN];
            if r[0] <= prev {
                return Err(CoreError::NonIncreasingTime {
                    name: "imu",
                    index,
                    previous: prev,
                    current: r[0],
                });
            }
        }
    }
    // Same size and alignment as [f64; 7]: the cast cannot fail for a whole number of rows.
    Ok(bytemuck::cast_slice(rows))
}

/// Checks that a record has at least two samples and strictly increasing time.
///
/// # Errors
/// [`CoreError::TooShort`] or [`CoreError::NonIncreasingTime`] naming the sample.
pub fn check_record(imu: &[ImuSample]) -> Result<(), CoreError> {
    if imu.len() < 2 {
        return Err(CoreError::TooShort {
            name: "imu",
            min: 2,
            found: imu.len(),
        });
    }
    for (k, w) in imu.windows(2).enumerate() {
        if !(w[1].time > w[0].time) {
            return Err(CoreError::NonIncreasingTime {
                name: "imu",
                index: k + 1,
                previous: w[0].time,
                current: w[1].time,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn good_rows_convert() {
        let rows = [0.0, 1., 2., 3., 4., 5., 6., 0.01, 1., 1., 1., 1., 1., 1.];
        let s = samples_from_rows(&rows).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s[1].to_row(), [0.01, 1., 1., 1., 1., 1., 1.]);
    }

    #[test]
    fn bad_shape_is_refused() {
        let e = samples_from_rows(&[0.0; 8]).unwrap_err();
        assert!(matches!(e, CoreError::BadShape { found: 8, .. }));
    }

    #[test]
    fn non_finite_names_row_and_field() {
        let mut rows = [0.0; 14];
        rows[7] = 1.0;
        rows[12] = f64::NAN;
        let e = samples_from_rows(&rows).unwrap_err();
        assert_eq!(
            e,
            CoreError::NonFinite {
                name: "imu",
                index: 1,
                field: "dv_y"
            }
        );
    }

    #[test]
    fn non_increasing_time_is_refused() {
        let rows = [1.0, 0., 0., 0., 0., 0., 0., 1.0, 0., 0., 0., 0., 0., 0.];
        let e = samples_from_rows(&rows).unwrap_err();
        assert!(matches!(e, CoreError::NonIncreasingTime { index: 1, .. }));
        assert!(e.to_string().contains("index 1"));
    }
}
