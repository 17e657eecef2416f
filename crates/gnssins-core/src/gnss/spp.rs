//! Single-point positioning from one epoch of pseudoranges: the receiver's position and
//! one clock offset per constellation by weighted least squares (Gauss-Newton), with the
//! satellites from broadcast ephemerides ([`super::ephemeris`]) and the signal's delays
//! from the broadcast ionosphere and a standard troposphere ([`super::atmosphere`]).
//!
//! Per satellite with a pseudorange `P` of its system's first signal (GPS L1 C/A `C1C`,
//! Galileo E1 `C1C`/`C1X`, BeiDou B1I `C2I`/`C2X`, GLONASS G1 `C1C`/`C1P` on the
//! satellite's own channel, [`super::broadcast`]): the transmission time
//! `t_tx = t_rx - P / c - dt_sat` (the satellite clock from the ephemeris at
//! `t_rx - P / c`), the satellite at `t_tx`, turned by the Earth's rotation during the
//! travel time, the predicted pseudorange
//! `rho + c dt_rx(system) - c (dt_sat - TGD) + I + T`, and its variance (as RTKLIB's
//! `varerr` with its default factors) `f^2 (0.3^2 + (0.3 / sin el)^2) + (0.5 I)^2 +
//! (0.3 / (sin el + 0.1))^2 + s_eph^2` m^2, with `f` 1.5 for GLONASS and 1 for the
//! others ([`Constellation::code_sd_factor`]), and `s_eph` the broadcast orbit and clock's error, 5 m for GLONASS and none
//! for the others ([`super::broadcast::Orbit::ephemeris_sd_m`]; RTKLIB's `vare`).
//! Satellites below the elevation mask are left out once the position is known to
//! within a kilometre; the iteration starts at the Earth's centre unless given a start.

use super::atmosphere::{klobuchar, look_angles, saastamoinen, scale_to, STANDARD_HUMIDITY};
use super::ephemeris::{sagnac_rotate, Constellation, SystemTime, C_LIGHT};
use super::observables::satellites;
use super::rinex_nav::NavFile;
use super::rinex_obs::{ObsEpoch, ObsFile};
use crate::earth::ecef_to_geodetic;
use crate::CoreError;
use nalgebra::{DMatrix, DVector, Vector3};

/// Settings of [`solve`].
#[derive(Debug, Clone, PartialEq)]
pub struct SppSettings {
    /// The constellations used.
    pub systems: Vec<Constellation>,
    /// Elevation mask (rad).
    pub elevation_mask: f64,
    /// Klobuchar alpha and beta (GPS broadcast), or None: no ionospheric correction.
    pub klobuchar: Option<([f64; 4], [f64; 4])>,
    /// Most Gauss-Newton iterations.
    pub max_iterations: usize,
    /// An epoch whose geometric dilution of precision exceeds this is refused (RTKLIB's
    /// `pos1-maxgdop`, 30 by default there and here): five satellites on one side of the
    /// sky put a position 25 m off with residuals of decimetres.
    pub max_gdop: f64,
}

impl Default for SppSettings {
    fn default() -> Self {
        Self {
            systems: vec![Constellation::Gps],
            elevation_mask: 15f64.to_radians(),
            klobuchar: None,
            max_iterations: 10,
            max_gdop: 30.0,
        }
    }
}

/// One epoch's solution.
#[derive(Debug, Clone, PartialEq)]
pub struct SppSolution {
    /// Reception time (GPS).
    pub time: SystemTime,
    /// Receiver position (ECEF, m).
    pub position: [f64; 3],
    /// Receiver clock offset per constellation used (`c dt`, m).
    pub clock_m: Vec<(Constellation, f64)>,
    /// The satellites used: system, number, elevation (rad), residual (m).
    pub used: Vec<(Constellation, u8, f64, f64)>,
    /// Iterations taken.
    pub iterations: usize,
}

/// The position of one epoch from its pseudoranges.
///
/// # Errors
/// Fewer usable satellites than unknowns (three plus one clock per constellation seen),
/// no convergence within `max_iterations`, or a geometry beyond `max_gdop`.
pub fn solve(
    epoch: &ObsEpoch,
    obs: &ObsFile,
    nav: &NavFile,
    start: Option<[f64; 3]>,
    s: &SppSettings,
) -> Result<SppSolution, CoreError> {
    let sats = satellites(epoch, obs, nav, &s.systems).satellites;
    let refuse = |reason: String| CoreError::InvalidParameter {
        name: "spp",
        reason: format!("epoch {} {:.3} s: {reason}", epoch.time.week, epoch.time.sow),
    };
    let mut x = Vector3::from(start.unwrap_or([0.0; 3]));
    let mut clocks: Vec<(Constellation, f64)> = Vec::new();
    for it in 1..=s.max_iterations {
        let known = x.norm() > 6.0e6 && x.norm() < 6.6e6 + 1e5;
        let (lat, lon, h) = if known { ecef_to_geodetic(&x) } else { (0.0, 0.0, 0.0) };
        // The rows: system, number, elevation, residual, line of sight, variance.
        let mut rows: Vec<(Constellation, u8, f64, f64, Vector3<f64>, f64)> = Vec::new();
        for r in &sats {
            let sat = Vector3::from(r.position);
            let tau = (sat - x).norm() / C_LIGHT;
            let p = Vector3::from(sagnac_rotate(&r.position, tau, r.system.omega_e()));
            let los = p - x;
            let rho = los.norm();
            let (az, el) = if known {
                look_angles(&x, lat, lon, &p)
            } else {
                (0.0, std::f64::consts::FRAC_PI_2)
            };
            if known && el < s.elevation_mask {
                continue;
            }
            let iono = match (&s.klobuchar, known) {
                (Some((a, b)), true) => scale_to(klobuchar(a, b, lat, lon, az, el, epoch.time.sow), r.frequency),
                _ => 0.0,
            };
            let tropo = if known {
                saastamoinen(lat, h, el, STANDARD_HUMIDITY)
            } else {
                0.0
            };
            let clock = clocks.iter().find(|c| c.0 == r.system).map_or(0.0, |c| c.1);
            let predicted = rho + clock - r.clock_m + iono + tropo;
            let sin_el = el.sin();
            let code = r.system.code_sd_factor().powi(2);
            let var = code * (0.09 + 0.09 / (sin_el * sin_el))
                + (0.5 * iono).powi(2)
                + (0.3 / (sin_el + 0.1)).powi(2)
                + r.ephemeris_sd_m * r.ephemeris_sd_m;
            rows.push((r.system, r.prn, el, r.pseudorange - predicted, -los / rho, var));
        }
        let mut systems: Vec<Constellation> = rows.iter().map(|r| r.0).collect();
        systems.sort_by_key(|c| c.letter());
        systems.dedup();
        let unknowns = 3 + systems.len();
        if rows.len() < unknowns {
            return Err(refuse(format!(
                "{} satellites above the mask, {unknowns} unknowns",
                rows.len()
            )));
        }
        let mut hm = DMatrix::<f64>::zeros(rows.len(), unknowns);
        let mut v = DVector::<f64>::zeros(rows.len());
        for (i, r) in rows.iter().enumerate() {
            let w = 1.0 / r.5.sqrt();
            for k in 0..3 {
                hm[(i, k)] = r.4[k] * w;
            }
            let j = systems.iter().position(|c| *c == r.0).expect("listed");
            hm[(i, 3 + j)] = w;
            v[i] = r.3 * w;
        }
        let dx = (hm.transpose() * &hm)
            .try_inverse()
            .map(|n| n * hm.transpose() * v)
            .ok_or_else(|| refuse("the satellites' geometry is singular".into()))?;
        x += Vector3::new(dx[0], dx[1], dx[2]);
        let mut next = Vec::with_capacity(systems.len());
        for (j, sys) in systems.iter().enumerate() {
            let old = clocks.iter().find(|c| c.0 == *sys).map_or(0.0, |c| c.1);
            next.push((*sys, old + dx[3 + j]));
        }
        clocks = next;
        if dx.norm() < 1e-4 {
            // GDOP from the unweighted geometry (as RTKLIB's).
            let mut g = DMatrix::<f64>::zeros(rows.len(), unknowns);
            for (i, r) in rows.iter().enumerate() {
                for k in 0..3 {
                    g[(i, k)] = r.4[k];
                }
                g[(i, 3 + systems.iter().position(|c| *c == r.0).expect("listed"))] = 1.0;
            }
            let gdop = (g.transpose() * &g)
                .try_inverse()
                .map_or(f64::INFINITY, |q| q.trace().sqrt());
            if !(gdop <= s.max_gdop) {
                return Err(refuse(format!("GDOP {gdop:.1} above {}", s.max_gdop)));
            }
            return Ok(SppSolution {
                time: epoch.time,
                position: [x.x, x.y, x.z],
                clock_m: clocks,
                used: rows.iter().map(|r| (r.0, r.1, r.2, r.3)).collect(),
                iterations: it,
            });
        }
    }
    Err(refuse(format!("no convergence in {} iterations", s.max_iterations)))
}
