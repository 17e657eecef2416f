//! A satellite's direction from the receiver and the delays of its signal in the
//! atmosphere, from broadcast parameters and a standard atmosphere:
//!
//! - [`look_angles`]: azimuth and elevation in the receiver's local level (geodetic
//!   north-east-down) frame;
//! - [`klobuchar`]: the ionospheric group delay of GPS L1 C/A by the broadcast model
//!   (IS-GPS-200, 20.3.3.5.2.5 and its figure 20-4); other frequencies scale it by
//!   `(f_L1 / f)^2` ([`scale_to`]);
//! - [`saastamoinen`]: the tropospheric delay, Saastamoinen's zenith delays (hydrostatic
//!   and wet, 1972) of a standard atmosphere at the receiver's height, each mapped by
//!   `1 / cos z` (the form of RTKLIB's `tropmodel`).
//!
//! Checked against a professional simulator's own delays per satellite and epoch
//! (`tests/atmosphere_oracle.rs`).

use super::ephemeris::C_LIGHT;
use crate::earth::c_en;
use nalgebra::Vector3;
use std::f64::consts::PI;

/// GPS L1 carrier frequency (Hz).
pub const F_L1: f64 = 1_575.42e6;
/// Relative humidity of the standard atmosphere used by [`saastamoinen`] where none is
/// measured (RTKLIB's default).
pub const STANDARD_HUMIDITY: f64 = 0.7;

/// Azimuth (rad, from north through east, in `[0, 2 pi)`) and elevation (rad) of the
/// satellite at `sat` (ECEF, m) seen from the receiver at `rx` (ECEF, m) at geodetic
/// latitude `lat` and longitude `lon` (rad).
pub fn look_angles(rx: &Vector3<f64>, lat: f64, lon: f64, sat: &Vector3<f64>) -> (f64, f64) {
    let d = c_en(lat, lon).transpose() * (sat - rx);
    let mut az = d.y.atan2(d.x);
    if az < 0.0 {
        az += 2.0 * PI;
        // -1e-17 rad is 0, not 2 pi rounded.
        if az >= 2.0 * PI {
            az = 0.0;
        }
    }
    let el = (-d.z).atan2(d.x.hypot(d.y));
    (az, el)
}

/// The ionospheric delay (m) of GPS L1 C/A at GPS seconds of week `sow` for a receiver at
/// geodetic `lat`, `lon` (rad) and a satellite at azimuth `az`, elevation `el` (rad), by
/// the broadcast Klobuchar coefficients `alpha` (s, s/semicircle, ...) and `beta` (s, ...).
/// Zero for a satellite below the horizon.
pub fn klobuchar(alpha: &[f64; 4], beta: &[f64; 4], lat: f64, lon: f64, az: f64, el: f64, sow: f64) -> f64 {
    if el <= 0.0 {
        return 0.0;
    }
    // The model works in semicircles.
    let e = el / PI;
    let psi = 0.0137 / (e + 0.11) - 0.022;
    let phi_i = (lat / PI + psi * az.cos()).clamp(-0.416, 0.416);
    let lambda_i = lon / PI + psi * az.sin() / (phi_i * PI).cos();
    let phi_m = phi_i + 0.064 * ((lambda_i - 1.617) * PI).cos();
    let t = (4.32e4 * lambda_i + sow).rem_euclid(86_400.0);
    let f = 1.0 + 16.0 * (0.53 - e).powi(3);
    let poly = |c: &[f64; 4]| c[0] + phi_m * (c[1] + phi_m * (c[2] + phi_m * c[3]));
    let amp = poly(alpha).max(0.0);
    let per = poly(beta).max(72_000.0);
    let x = 2.0 * PI * (t - 50_400.0) / per;
    let delay_s = if x.abs() < 1.57 {
        f * (5e-9 + amp * (1.0 - x * x / 2.0 + x.powi(4) / 24.0))
    } else {
        f * 5e-9
    };
    C_LIGHT * delay_s
}

/// A group delay of GPS L1 (m) at frequency `f` (Hz): the ionosphere's delay goes with
/// `1 / f^2`.
pub fn scale_to(delay_l1: f64, f: f64) -> f64 {
    delay_l1 * (F_L1 / f).powi(2)
}

/// The tropospheric delay (m) at elevation `el` (rad) of a receiver at geodetic latitude
/// `lat` (rad) and height `height` (m), in a standard atmosphere of relative humidity
/// `humidity` (0 to 1): pressure `1013.25 (1 - 2.2557e-5 h)^5.2568` hPa, temperature
/// `288.16 - 6.5e-3 h` K, water vapour `6.108 rh exp((17.15 T - 4684) / (T - 38.45))` hPa;
/// hydrostatic `0.0022768 P / (1 - 0.00266 cos 2 lat - 0.00028 h_km)` and wet
/// `0.002277 (1255 / T + 0.05) e` zenith delays, mapped by `1 / cos z`. Zero below the
/// horizon and outside -100 m .. 10 km (the standard atmosphere's range).
pub fn saastamoinen(lat: f64, height: f64, el: f64, humidity: f64) -> f64 {
    if el <= 0.0 || !(-100.0..=1e4).contains(&height) {
        return 0.0;
    }
    let h = height.max(0.0);
    let pressure = 1013.25 * (1.0 - 2.2557e-5 * h).powf(5.2568);
    let temperature = 15.0 - 6.5e-3 * h + 273.16;
    let vapour = 6.108 * humidity * ((17.15 * temperature - 4684.0) / (temperature - 38.45)).exp();
    let cos_z = (PI / 2.0 - el).cos();
    let hydrostatic = 0.002_276_8 * pressure / (1.0 - 0.002_66 * (2.0 * lat).cos() - 0.000_28 * h / 1e3) / cos_z;
    let wet = 0.002_277 * (1255.0 / temperature + 0.05) * vapour / cos_z;
    hydrostatic + wet
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::earth::geodetic_to_ecef;

    #[test]
    fn look_angles_of_points_due_north_east_and_above() {
        let (lat, lon) = (0.6, 0.3);
        let rx = geodetic_to_ecef(lat, lon, 100.0);
        let c = c_en(lat, lon);
        for (ned, az, el) in [
            (Vector3::new(1e6, 0.0, -1e6), 0.0, PI / 4.0),
            (Vector3::new(0.0, 2e6, 0.0), PI / 2.0, 0.0),
            (
                Vector3::new(-1e6, -1e6, -2f64.sqrt() * 1e6 * 3f64.sqrt()),
                1.25 * PI,
                PI / 3.0,
            ),
        ] {
            let (a, e) = look_angles(&rx, lat, lon, &(rx + c * ned));
            assert!((0.0..2.0 * PI).contains(&a));
            let da = (a - az + PI).rem_euclid(2.0 * PI) - PI;
            assert!(da.abs() < 1e-12 && (e - el).abs() < 1e-12, "{a} {e}");
        }
    }

    #[test]
    fn klobuchar_at_night_is_its_floor_and_by_day_its_cosine() {
        // No amplitude: the night-time 5 ns times the obliquity factor.
        let zero = [0.0; 4];
        let d = klobuchar(&zero, &[1e5, 0.0, 0.0, 0.0], 0.5, 0.2, 1.0, PI / 2.0, 10_000.0);
        let f = 1.0 + 16.0 * (0.53f64 - 0.5).powi(3);
        assert!((d - C_LIGHT * 5e-9 * f).abs() < 1e-12, "{d}");
        // At the local 14 h peak with a constant amplitude A: 5 ns + A.
        let a = [2e-8, 0.0, 0.0, 0.0];
        let lon = 0.0;
        let d = klobuchar(&a, &[1e5, 0.0, 0.0, 0.0], 0.0, lon, 0.0, PI / 2.0, 50_400.0);
        assert!((d - C_LIGHT * (5e-9 + 2e-8) * f).abs() < 1e-9, "{d}");
        assert_eq!(klobuchar(&a, &zero, 0.0, 0.0, 0.0, -0.1, 50_400.0), 0.0);
    }

    #[test]
    fn saastamoinen_at_the_zenith_and_lower() {
        // Sea level at 45 deg: 2.3 m of hydrostatic and 0.1-0.2 m of wet zenith delay.
        let z = saastamoinen(PI / 4.0, 0.0, PI / 2.0, STANDARD_HUMIDITY);
        assert!(z > 2.35 && z < 2.6, "{z}");
        let dry = saastamoinen(PI / 4.0, 0.0, PI / 2.0, 0.0);
        assert!((dry - 0.002_276_8 * 1013.25).abs() < 1e-9, "{dry}");
        // 1 / sin(el) away from the zenith, less above, none below.
        let at30 = saastamoinen(PI / 4.0, 0.0, PI / 6.0, STANDARD_HUMIDITY);
        assert!((at30 - 2.0 * z).abs() < 1e-9);
        assert!(saastamoinen(PI / 4.0, 2000.0, PI / 2.0, STANDARD_HUMIDITY) < 0.8 * z);
        assert_eq!(saastamoinen(PI / 4.0, 0.0, -0.01, STANDARD_HUMIDITY), 0.0);
    }
}
