//! WGS84 earth model: radii of curvature, normal gravity, earth rate, transport rate,
//! geodetic <-> ECEF.
//!
//! # References
//!
//! * NIMA TR8350.2, *Department of Defense World Geodetic System 1984*, 3rd ed. (2000):
//!   defining and derived constants (Tables 3.1, 3.3, 3.4), Somigliana's closed formula
//!   (eq. 4-1) and the normal gravity above the ellipsoid (eq. 4-3).
//! * P. D. Groves, *Principles of GNSS, Inertial, and Multisensor Integrated Navigation
//!   Systems*, 2nd ed. (2013): radii of curvature and curvilinear <-> Cartesian position
//!   (Chapter 2), earth and transport rates in the local navigation frame (Chapter 5).

use nalgebra::Vector3;

/// WGS84 semi-major axis `a` (m). TR8350.2 Table 3.1.
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS84 flattening `f`. TR8350.2 Table 3.1.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// WGS84 semi-minor axis `b = a (1 - f)` (m).
pub const WGS84_B: f64 = WGS84_A * (1.0 - WGS84_F);
/// WGS84 first eccentricity squared `e^2 = f (2 - f)`.
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);
/// WGS84 earth rotation rate `omega_ie` (rad/s). TR8350.2 Table 3.1.
pub const OMEGA_IE: f64 = 7.292_115e-5;
/// WGS84 earth gravitational constant GM (m^3/s^2). TR8350.2 Table 3.1.
pub const WGS84_GM: f64 = 3.986_004_418e14;
/// Normal gravity at the equator `gamma_e` (m/s^2). TR8350.2 Table 3.4.
pub const GAMMA_EQUATOR: f64 = 9.780_325_335_9;
/// Normal gravity at the poles `gamma_p` (m/s^2). TR8350.2 Table 3.4.
pub const GAMMA_POLE: f64 = 9.832_184_937_8;
/// Somigliana's constant `k = (b gamma_p - a gamma_e) / (a gamma_e)`, as published in
/// TR8350.2 Table 3.4 (computing it from the rounded `gamma_e`, `gamma_p` loses 3e-9).
pub const SOMIGLIANA_K: f64 = 0.001_931_852_652_41;
/// `m = omega^2 a^2 b / GM`, used by the height correction. TR8350.2 Table 3.3.
pub const GRAVITY_M: f64 = OMEGA_IE * OMEGA_IE * WGS84_A * WGS84_A * WGS84_B / WGS84_GM;

/// Meridian radius of curvature `M` and prime-vertical radius `N` (m) at geodetic
/// latitude with sine `sin_lat` (Groves Ch. 2).
///
/// # Units
/// Returns `(M, N)` in metres.
#[inline]
pub fn radii_from_sin(sin_lat: f64) -> (f64, f64) {
    let w2 = 1.0 - WGS84_E2 * sin_lat * sin_lat;
    let w = w2.sqrt();
    let n = WGS84_A / w;
    let m = n * (1.0 - WGS84_E2) / w2;
    (m, n)
}

/// Meridian and prime-vertical radii of curvature `(M, N)` (m) at latitude `lat` (rad).
///
/// # Examples
/// ```
/// use gnssins_core::earth::{radii, WGS84_A};
/// let (_m, n) = radii(0.0);
/// assert!((n - WGS84_A).abs() < 1e-9);
/// ```
#[inline]
pub fn radii(lat: f64) -> (f64, f64) {
    radii_from_sin(lat.sin())
}

/// Normal gravity magnitude (m/s^2) at geodetic latitude with sine `sin_lat` and
/// ellipsoidal height `height` (m): Somigliana's closed formula (TR8350.2 eq. 4-1) with
/// the second-order height correction (TR8350.2 eq. 4-3).
#[inline]
pub fn normal_gravity_from_sin(sin_lat: f64, height: f64) -> f64 {
    let s2 = sin_lat * sin_lat;
    let gamma0 = GAMMA_EQUATOR * (1.0 + SOMIGLIANA_K * s2) / (1.0 - WGS84_E2 * s2).sqrt();
    let linear = 2.0 / WGS84_A * (1.0 + WGS84_F + GRAVITY_M - 2.0 * WGS84_F * s2);
    let quadratic = 3.0 / (WGS84_A * WGS84_A);
    gamma0 * (1.0 - linear * height + quadratic * height * height)
}

/// Normal gravity magnitude (m/s^2) at latitude `lat` (rad) and height `height` (m).
///
/// # Examples
/// ```
/// use gnssins_core::earth::normal_gravity;
/// assert!((normal_gravity(0.0, 0.0) - 9.780_325_335_9).abs() < 1e-12);
/// ```
#[inline]
pub fn normal_gravity(lat: f64, height: f64) -> f64 {
    normal_gravity_from_sin(lat.sin(), height)
}

/// Normal gravity vector in the NED frame (m/s^2): `[0, 0, gamma]`. The deflection of the
/// normal gravity vector from the ellipsoid normal above the ellipsoid (< 1e-8 rad at
/// helicopter heights) is neglected here, and everywhere in gnssins consistently.
#[inline]
pub fn gravity_n(lat: f64, height: f64) -> Vector3<f64> {
    Vector3::new(0.0, 0.0, normal_gravity(lat, height))
}

/// Earth rotation rate resolved in NED, `omega_ie_n` (rad/s), from the sine and cosine
/// of latitude (Groves Ch. 5).
#[inline]
pub fn omega_ie_n_from(sin_lat: f64, cos_lat: f64) -> Vector3<f64> {
    Vector3::new(OMEGA_IE * cos_lat, 0.0, -OMEGA_IE * sin_lat)
}

/// Earth rotation rate resolved in NED, `omega_ie_n` (rad/s), at latitude `lat` (rad).
#[inline]
pub fn omega_ie_n(lat: f64) -> Vector3<f64> {
    let (s, c) = lat.sin_cos();
    omega_ie_n_from(s, c)
}

/// Transport rate `omega_en_n` (rad/s): the rotation of the NED frame with respect to the
/// earth caused by moving over the curved ellipsoid (Groves Ch. 5).
///
/// `m_h = M + h`, `n_h = N + h` (m); `tan_lat` the tangent of latitude; `v_n` (m/s).
#[inline]
pub fn omega_en_n_from(v_n: &Vector3<f64>, m_h: f64, n_h: f64, tan_lat: f64) -> Vector3<f64> {
    Vector3::new(v_n.y / n_h, -v_n.x / m_h, -v_n.y * tan_lat / n_h)
}

/// Transport rate `omega_en_n` (rad/s) at latitude `lat` (rad), height `height` (m), with
/// NED velocity `v_n` (m/s).
#[inline]
pub fn omega_en_n(lat: f64, height: f64, v_n: &Vector3<f64>) -> Vector3<f64> {
    let (m, n) = radii(lat);
    omega_en_n_from(v_n, m + height, n + height, lat.tan())
}

/// Geodetic (latitude, longitude in rad, ellipsoidal height in m) to ECEF (m)
/// (Groves Ch. 2).
///
/// # Examples
/// ```
/// use gnssins_core::earth::{geodetic_to_ecef, WGS84_A};
/// let r = geodetic_to_ecef(0.0, 0.0, 0.0);
/// assert!((r.x - WGS84_A).abs() < 1e-9);
/// ```
pub fn geodetic_to_ecef(lat: f64, lon: f64, height: f64) -> Vector3<f64> {
    let (sl, cl) = lat.sin_cos();
    let (so, co) = lon.sin_cos();
    let (_, n) = radii_from_sin(sl);
    Vector3::new(
        (n + height) * cl * co,
        (n + height) * cl * so,
        (n * (1.0 - WGS84_E2) + height) * sl,
    )
}

/// Largest number of fixed-point iterations in [`ecef_to_geodetic`]; convergence to
/// below 1e-15 rad takes three or four for points within 10^5 m of the ellipsoid.
const ECEF_TO_GEODETIC_MAX_ITER: usize = 10;
/// Convergence threshold of the latitude iteration (rad); 1e-15 rad is 6 nm on the ground.
const ECEF_TO_GEODETIC_TOL_RAD: f64 = 1e-15;

/// ECEF (m) to geodetic `(lat, lon, height)` (rad, rad, m).
///
/// Latitude by fixed-point iteration on `tan(lat) = (z + e^2 N sin(lat)) / p`, started
/// from Bowring's parametric-latitude estimate, until it changes by less than 1e-15 rad;
/// height from the better conditioned of the two projections.
pub fn ecef_to_geodetic(r_e: &Vector3<f64>) -> (f64, f64, f64) {
    let p = r_e.x.hypot(r_e.y);
    let lon = r_e.y.atan2(r_e.x);
    if p < 1e-9 {
        // On the polar axis: latitude +-90 deg, height above the pole.
        let lat = std::f64::consts::FRAC_PI_2.copysign(r_e.z);
        return (lat, 0.0, r_e.z.abs() - WGS84_B);
    }
    // Bowring's start value from the parametric latitude.
    let ep2 = WGS84_E2 / (1.0 - WGS84_E2);
    let u = (r_e.z * WGS84_A).atan2(p * WGS84_B);
    let (su, cu) = u.sin_cos();
    let mut lat = (r_e.z + ep2 * WGS84_B * su * su * su).atan2(p - WGS84_E2 * WGS84_A * cu * cu * cu);
    for _ in 0..ECEF_TO_GEODETIC_MAX_ITER {
        let (_, n) = radii(lat);
        let next = (r_e.z + WGS84_E2 * n * lat.sin()).atan2(p);
        let done = (next - lat).abs() < ECEF_TO_GEODETIC_TOL_RAD;
        lat = next;
        if done {
            break;
        }
    }
    let (sl, cl) = lat.sin_cos();
    let (_, n) = radii_from_sin(sl);
    let height = if cl.abs() > sl.abs() {
        p / cl - n
    } else {
        r_e.z / sl - n * (1.0 - WGS84_E2)
    };
    (lat, lon, height)
}

/// Rotation from NED at `(lat, lon)` to ECEF, `c_en` (Groves Ch. 2).
pub fn c_en(lat: f64, lon: f64) -> nalgebra::Matrix3<f64> {
    let (sl, cl) = lat.sin_cos();
    let (so, co) = lon.sin_cos();
    nalgebra::Matrix3::new(
        -sl * co,
        -so,
        -cl * co, //
        -sl * so,
        co,
        -cl * so, //
        cl,
        0.0,
        -sl,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_gravity_matches_published_equator_and_pole() {
        // TR8350.2 Table 3.4.
        assert!((normal_gravity(0.0, 0.0) - 9.780_325_335_9).abs() < 1e-10);
        assert!((normal_gravity(std::f64::consts::FRAC_PI_2, 0.0) - 9.832_184_937_8).abs() < 1e-10);
    }

    #[test]
    fn derived_constants_match_tr8350() {
        // k agrees with its definition from gamma_e and gamma_p (eq. 4-2) to their rounding;
        // m = 0.00344978650684 (Table 3.3).
        let k = (WGS84_B * GAMMA_POLE - WGS84_A * GAMMA_EQUATOR) / (WGS84_A * GAMMA_EQUATOR);
        assert!((SOMIGLIANA_K - k).abs() < 1e-11);
        assert!((GRAVITY_M - 0.003_449_786_506_84).abs() < 1e-13);
        // Table 3.3: b = 6356752.3142 m, e^2 = 6.69437999014e-3.
        assert!((WGS84_B - 6_356_752.314_2).abs() < 1e-4);
        assert!((WGS84_E2 - 6.694_379_990_14e-3).abs() < 1e-14);
    }

    #[test]
    fn free_air_gradient_is_about_0_3086_mgal_per_m() {
        // The normal free-air gradient -0.3086 mGal/m (Hofmann-Wellenhof & Moritz,
        // Physical Geodesy, 2nd ed., Ch. 2), 1 mGal = 1e-5 m/s^2.
        let lat = 45f64.to_radians();
        let grad = (normal_gravity(lat, 100.0) - normal_gravity(lat, 0.0)) / 100.0;
        assert!((grad + 0.3086e-5).abs() < 0.002e-5, "gradient {grad}");
    }

    #[test]
    fn radii_at_equator_and_pole() {
        let (m0, n0) = radii(0.0);
        assert!((n0 - WGS84_A).abs() < 1e-9);
        assert!((m0 - WGS84_A * (1.0 - WGS84_E2)).abs() < 1e-6);
        let (m90, n90) = radii(std::f64::consts::FRAC_PI_2);
        // At the pole both equal a^2 / b.
        let polar = WGS84_A * WGS84_A / WGS84_B;
        assert!((m90 - polar).abs() < 1e-6 && (n90 - polar).abs() < 1e-6);
    }

    #[test]
    fn ecef_of_reference_points() {
        let r = geodetic_to_ecef(std::f64::consts::FRAC_PI_2, 0.3, 0.0);
        assert!(r.x.abs() < 1e-6 && r.y.abs() < 1e-6 && (r.z - WGS84_B).abs() < 1e-6);
        let r = geodetic_to_ecef(0.0, std::f64::consts::FRAC_PI_2, 100.0);
        assert!(r.x.abs() < 1e-6 && (r.y - WGS84_A - 100.0).abs() < 1e-6);
    }

    #[test]
    fn ecef_round_trip() {
        for &lat_deg in &[-89.999, -60.0, -1.0, 0.0, 23.4, 48.2, 75.0, 89.9999] {
            for &lon_deg in &[-179.9, -45.0, 0.0, 16.37, 120.0] {
                for &h in &[-100.0, 0.0, 350.0, 12_000.0] {
                    let (lat, lon) = (f64::to_radians(lat_deg), f64::to_radians(lon_deg));
                    let (lat2, lon2, h2) = ecef_to_geodetic(&geodetic_to_ecef(lat, lon, h));
                    assert!((lat2 - lat).abs() < 1e-13, "lat {lat_deg} {lon_deg} {h}");
                    assert!((lon2 - lon).abs() < 1e-13);
                    assert!((h2 - h).abs() < 1e-6, "h {h2} vs {h}");
                }
            }
        }
    }

    #[test]
    fn c_en_maps_down_to_minus_radial_at_equator() {
        let c = c_en(0.0, 0.0);
        let down_e = c * Vector3::new(0.0, 0.0, 1.0);
        assert!((down_e - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-15);
        let c = c_en(0.7, 1.1);
        assert!((c.transpose() * c - nalgebra::Matrix3::identity()).norm() < 1e-14);
    }

    #[test]
    fn transport_rate_of_eastward_motion() {
        let v = Vector3::new(0.0, 100.0, 0.0);
        let w = omega_en_n(0.0, 0.0, &v);
        assert!((w.x - 100.0 / WGS84_A).abs() < 1e-15 && w.y == 0.0 && w.z.abs() < 1e-18);
    }
}
