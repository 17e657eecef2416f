//! GLONASS broadcast ephemerides: the satellite's state at a reference time in PZ-90
//! (position, velocity and the luni-solar acceleration, Earth-fixed) carried to the
//! wanted time by integrating the equations of motion of the GLONASS interface control
//! document (ICD GLONASS 5.1, 2008, A.3.1.2): the central field with the `J2` term and
//! the Earth's rotation in the rotating frame,
//!
//! `dv/dt = -mu r / |r|^3 - 3/2 J2 mu a_e^2 / |r|^5 (r (1 - 5 z^2/|r|^2) + 2 z e_z)
//!          + w^2 (x, y, 0) + 2 w (v_y, -v_x, 0) + a_ls`,
//!
//! by fourth-order Runge-Kutta in steps of at most 60 s (as RTKLIB's `geph2pos`). The
//! clock: `dt = -tau_n + gamma_n (t - t_b)` (the relativistic term is in the broadcast
//! values). Time tags are UTC(SU) in the files, carried to GPS time by the leap seconds.

use super::ephemeris::{SatelliteState, SystemTime, WEEK_S};

/// PZ-90's gravitational constant (m^3/s^2).
pub const MU: f64 = 3.986_004_4e14;
/// Its `J2` (ICD 5.1, Table 3.2).
pub const J2: f64 = 1.082_625_7e-3;
/// Its equatorial radius (m).
pub const A_E: f64 = 6_378_136.0;
/// The Earth's rotation rate of PZ-90 (rad/s).
pub const OMEGA_E: f64 = 7.292_115e-5;
/// The longest integration step (s).
const STEP_S: f64 = 60.0;
/// An ephemeris is used within this of its reference time (s, RTKLIB's `MAXDTOE_GLO`).
pub const MAX_AGE_S: f64 = 1800.0;
/// G1's FDMA carrier: 1602 MHz plus the channel number times 0.5625 MHz.
pub const G1_BASE_HZ: f64 = 1_602.0e6;
/// G1's channel spacing (Hz).
pub const G1_STEP_HZ: f64 = 0.5625e6;

/// One GLONASS broadcast ephemeris (a RINEX 3.05 Table A10 record).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GlonassEphemeris {
    /// Slot number.
    pub slot: u8,
    /// Reference time `t_b` (GPS time).
    pub toe: SystemTime,
    /// Clock bias `-tau_n` (s).
    pub clock_bias: f64,
    /// Relative frequency bias `gamma_n`.
    pub gamma: f64,
    /// Position at `t_b`, PZ-90 (m).
    pub position: [f64; 3],
    /// Velocity (m/s).
    pub velocity: [f64; 3],
    /// Luni-solar acceleration (m/s^2).
    pub acceleration: [f64; 3],
    /// Health (0 healthy).
    pub health: f64,
    /// FDMA channel number (-7 .. 6).
    pub channel: i8,
}

/// GPS minus UTC (s) at a UTC calendar day count from 1970-01-01, from the leap seconds
/// since 1999 (the IERS bulletins: 13 s from 1999-01-01 to 18 s from 2017-01-01).
pub fn gps_minus_utc(days_since_1970: i64) -> f64 {
    // The first day of each new value, as days from 1970-01-01.
    const STEPS: [(i64, f64); 5] = [
        (13_149, 14.0), // 2006-01-01
        (14_245, 15.0), // 2009-01-01
        (15_522, 16.0), // 2012-07-01
        (16_617, 17.0), // 2015-07-01
        (17_167, 18.0), // 2017-01-01
    ];
    STEPS
        .iter()
        .rev()
        .find(|(d, _)| days_since_1970 >= *d)
        .map_or(13.0, |s| s.1)
}

fn derivative(x: &[f64; 6], acc: &[f64; 3]) -> [f64; 6] {
    let (px, py, pz) = (x[0], x[1], x[2]);
    let r2 = px * px + py * py + pz * pz;
    let r = r2.sqrt();
    let r3 = r2 * r;
    let a = 1.5 * J2 * MU * A_E * A_E / (r2 * r3);
    let b = 5.0 * pz * pz / r2;
    let c = -MU / r3 - a * (1.0 - b);
    let w2 = OMEGA_E * OMEGA_E;
    [
        x[3],
        x[4],
        x[5],
        (c + w2) * px + 2.0 * OMEGA_E * x[4] + acc[0],
        (c + w2) * py - 2.0 * OMEGA_E * x[3] + acc[1],
        (c - 2.0 * a) * pz + acc[2],
    ]
}

fn rk4(x: &mut [f64; 6], acc: &[f64; 3], h: f64) {
    let add = |x: &[f64; 6], k: &[f64; 6], f: f64| std::array::from_fn::<f64, 6, _>(|i| x[i] + k[i] * f);
    let k1 = derivative(x, acc);
    let k2 = derivative(&add(x, &k1, h / 2.0), acc);
    let k3 = derivative(&add(x, &k2, h / 2.0), acc);
    let k4 = derivative(&add(x, &k3, h), acc);
    for i in 0..6 {
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
}

impl GlonassEphemeris {
    /// The satellite at the GPS time `t` (its transmission time, the satellite's clock
    /// already taken off, as for [`super::ephemeris::Keplerian::state`]): position and
    /// velocity in PZ-90, its clock offset and drift.
    pub fn state(&self, t: &SystemTime) -> SatelliteState {
        let dt = t.diff(&self.toe);
        let clock = self.clock_bias + self.gamma * dt;
        let mut x = [
            self.position[0],
            self.position[1],
            self.position[2],
            self.velocity[0],
            self.velocity[1],
            self.velocity[2],
        ];
        let mut left = dt;
        while left.abs() > 1e-9 {
            let h = left.clamp(-STEP_S, STEP_S);
            rk4(&mut x, &self.acceleration, h);
            left -= h;
        }
        SatelliteState {
            position: [x[0], x[1], x[2]],
            velocity: [x[3], x[4], x[5]],
            clock_s: clock,
            clock_drift: self.gamma,
        }
    }

    /// G1's carrier frequency (Hz) of the satellite's channel.
    pub fn g1_frequency(&self) -> f64 {
        G1_BASE_HZ + f64::from(self.channel) * G1_STEP_HZ
    }
}

/// The healthy ephemeris of `slot` nearest in time to `t` within [`MAX_AGE_S`].
pub fn select<'a>(ephs: &'a [GlonassEphemeris], slot: u8, t: &SystemTime) -> Option<&'a GlonassEphemeris> {
    ephs.iter()
        .filter(|e| e.slot == slot && e.health == 0.0)
        .map(|e| (e, t.diff(&e.toe).abs()))
        .filter(|(_, d)| *d <= MAX_AGE_S)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(e, _)| e)
}

/// A week-wrapped GPS time `sow` seconds after `t`.
pub fn after(t: &SystemTime, sow: f64) -> SystemTime {
    let mut s = SystemTime {
        week: t.week,
        sow: t.sow + sow,
    };
    while s.sow >= WEEK_S {
        s.sow -= WEEK_S;
        s.week += 1;
    }
    while s.sow < 0.0 {
        s.sow += WEEK_S;
        s.week -= 1;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_leap_seconds_step_on_their_days() {
        assert_eq!(gps_minus_utc(17_166), 17.0);
        assert_eq!(gps_minus_utc(17_167), 18.0);
        assert_eq!(gps_minus_utc(19_365), 18.0);
        assert_eq!(gps_minus_utc(10_000), 13.0);
    }

    #[test]
    fn the_integration_runs_back_to_where_it_started() {
        // R01 of the Skydel file (km, km/s, km/s^2 there): 900 s forward and back again.
        let x0 = [
            8_191_641.601562,
            17_383_823.730_47,
            -16_778_729.003_91,
            -1_688.965797424,
            -1_560.025215149,
            -2_440.091133118,
        ];
        let acc = [3.725290298462e-6, 2.793967723846e-6, -9.313225746155e-7];
        let mut x = x0;
        for _ in 0..15 {
            rk4(&mut x, &acc, 60.0);
        }
        let moved = ((x[0] - x0[0]).powi(2) + (x[1] - x0[1]).powi(2) + (x[2] - x0[2]).powi(2)).sqrt();
        assert!(moved > 2.0e6, "{moved}");
        for _ in 0..15 {
            rk4(&mut x, &acc, -60.0);
        }
        for i in 0..3 {
            assert!((x[i] - x0[i]).abs() < 1e-3, "{i}: {}", x[i] - x0[i]);
            assert!((x[i + 3] - x0[i + 3]).abs() < 1e-6);
        }
        // The radius of a GLONASS orbit, 25 500 km, and its speed, 3.95 km/s inertial.
        let r = (x0[0] * x0[0] + x0[1] * x0[1] + x0[2] * x0[2]).sqrt();
        assert!((r - 25_510e3).abs() < 50e3, "{r}");
    }
}
