//! Satellite positions and clocks from broadcast Keplerian ephemerides (GPS, Galileo,
//! BeiDou), after the interface specifications: IS-GPS-200 (Table 20-IV, the user
//! algorithm for the ephemeris, and 20.3.3.3.3.1, the satellite clock with the
//! relativistic term), the Galileo OS SIS ICD (5.1.1, 5.1.4) and the BeiDou ICD B1I
//! (5.2.4.12, with the rotation of the geostationary satellites' orbits).
//!
//! Times are the system's own week and seconds of week ([`SystemTime`]); BeiDou Time is
//! GPS time minus 14 s with its weeks counted from 2006, Galileo System Time runs with GPS
//! time (its week numbers in RINEX 3 continue GPS's).
//!
//! Positions are in the Earth-fixed frame at the time given (transmission time): a
//! receiver's range takes the Earth's rotation during the signal's travel on top
//! ([`sagnac_rotate`]).

/// Speed of light (m/s).
pub const C_LIGHT: f64 = 299_792_458.0;
/// Seconds per week.
pub const WEEK_S: f64 = 604_800.0;
/// GPS weeks before BeiDou week 0 (2006-01-01), and the seconds BDT runs behind GPST.
pub const BDT_WEEK_OFFSET: i32 = 1356;
/// BDT = GPST - 14 s.
pub const BDT_MINUS_GPST_S: f64 = -14.0;

/// A global constellation: GPS, Galileo and BeiDou with Keplerian broadcast orbits,
/// GLONASS with its state vectors ([`super::glonass`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Constellation {
    /// GPS.
    Gps,
    /// Galileo.
    Galileo,
    /// BeiDou.
    BeiDou,
    /// GLONASS.
    Glonass,
}

impl Constellation {
    /// The constellation's RINEX letter.
    pub fn letter(self) -> char {
        match self {
            Self::Gps => 'G',
            Self::Galileo => 'E',
            Self::BeiDou => 'C',
            Self::Glonass => 'R',
        }
    }
    /// The constellation of a RINEX system letter, None for the regional systems.
    pub fn from_letter(letter: char) -> Option<Self> {
        match letter {
            'G' => Some(Self::Gps),
            'E' => Some(Self::Galileo),
            'C' => Some(Self::BeiDou),
            'R' => Some(Self::Glonass),
            _ => None,
        }
    }
    /// Gravitational constant of the system's orbit model (m^3/s^2).
    pub fn mu(self) -> f64 {
        match self {
            Self::Gps => 3.986_005e14,
            Self::Galileo | Self::BeiDou => 3.986_004_418e14,
            Self::Glonass => super::glonass::MU,
        }
    }
    /// Earth rotation rate of the system's orbit model (rad/s).
    pub fn omega_e(self) -> f64 {
        match self {
            Self::Gps | Self::Galileo => 7.292_115_146_7e-5,
            Self::BeiDou => 7.292_115e-5,
            Self::Glonass => super::glonass::OMEGA_E,
        }
    }
    /// The system's code sigma over GPS's (RTKLIB's `EFACT_*`): 1.5 for GLONASS (its wider
    /// chips and the receivers' delays by FDMA channel), 1 for the others.
    pub fn code_sd_factor(self) -> f64 {
        match self {
            Self::Glonass => 1.5,
            Self::Gps | Self::Galileo | Self::BeiDou => 1.0,
        }
    }
    /// The relativistic clock constant `F = -2 sqrt(mu) / c^2` (s/m^0.5).
    pub fn relativistic_f(self) -> f64 {
        -2.0 * self.mu().sqrt() / (C_LIGHT * C_LIGHT)
    }
}

/// A time in a system's own week and seconds of week.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SystemTime {
    /// Week number.
    pub week: i32,
    /// Seconds of week.
    pub sow: f64,
}

impl SystemTime {
    /// `self - other` (s), exact to the seconds of week's precision.
    pub fn diff(&self, other: &SystemTime) -> f64 {
        f64::from(self.week - other.week) * WEEK_S + (self.sow - other.sow)
    }

    /// This GPS time in the system's time scale (GLONASS's ephemerides are read into
    /// GPS time, [`super::glonass`]).
    pub fn from_gps(gps: &SystemTime, sys: Constellation) -> SystemTime {
        match sys {
            Constellation::Gps | Constellation::Galileo | Constellation::Glonass => *gps,
            Constellation::BeiDou => {
                let mut t = SystemTime {
                    week: gps.week - BDT_WEEK_OFFSET,
                    sow: gps.sow + BDT_MINUS_GPST_S,
                };
                if t.sow < 0.0 {
                    t.sow += WEEK_S;
                    t.week -= 1;
                }
                t
            }
        }
    }
}

/// One broadcast Keplerian ephemeris and clock (the fields of a RINEX 3 navigation
/// record; angles in rad, rates in rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keplerian {
    /// Constellation.
    pub system: Constellation,
    /// Satellite number (PRN).
    pub prn: u8,
    /// Clock reference time (system time).
    pub toc: SystemTime,
    /// Clock bias (s), drift (s/s), drift rate (s/s^2).
    pub af: [f64; 3],
    /// Issue of data (IODE, IODnav, AODE).
    pub iode: f64,
    /// Orbit radius sine correction (m).
    pub crs: f64,
    /// Mean motion difference (rad/s).
    pub delta_n: f64,
    /// Mean anomaly at the reference time (rad).
    pub m0: f64,
    /// Argument of latitude cosine correction (rad).
    pub cuc: f64,
    /// Eccentricity.
    pub e: f64,
    /// Argument of latitude sine correction (rad).
    pub cus: f64,
    /// Square root of the semi-major axis (m^0.5).
    pub sqrt_a: f64,
    /// Ephemeris reference time (system time; its week from the record).
    pub toe: SystemTime,
    /// Inclination cosine correction (rad).
    pub cic: f64,
    /// Longitude of the ascending node at the week's start (rad).
    pub omega0: f64,
    /// Inclination sine correction (rad).
    pub cis: f64,
    /// Inclination at the reference time (rad).
    pub i0: f64,
    /// Orbit radius cosine correction (m).
    pub crc: f64,
    /// Argument of perigee (rad).
    pub omega: f64,
    /// Rate of the right ascension (rad/s).
    pub omega_dot: f64,
    /// Rate of the inclination (rad/s).
    pub idot: f64,
    /// Group delays (s): GPS TGD; Galileo BGD E1/E5a, BGD E1/E5b; BeiDou TGD1 (B1/B3),
    /// TGD2 (B2/B3).
    pub group_delay: [f64; 2],
    /// Health (0: healthy).
    pub health: f64,
    /// Galileo: the data sources field (bit 0 I/NAV E1-B, bit 1 F/NAV, bit 9 E5b); else 0.
    pub data_sources: f64,
}

/// A satellite at one time: ECEF position (m) and velocity (m/s) in the frame at that
/// time, and its clock offset (s, the relativistic term included, no group delay).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SatelliteState {
    /// ECEF position (m).
    pub position: [f64; 3],
    /// ECEF velocity (m/s).
    pub velocity: [f64; 3],
    /// Clock offset (s): add `c dt` to the range it shortens.
    pub clock_s: f64,
    /// Clock drift (s/s).
    pub clock_drift: f64,
}

/// Whether a BeiDou satellite is geostationary (BDS-2 C01-C05, BDS-3 C59-C63).
pub fn beidou_geo(prn: u8) -> bool {
    prn <= 5 || (59..=63).contains(&prn)
}

/// `t - ref` wrapped into half a week, as the interface specifications ask.
fn tk(dt: f64) -> f64 {
    if dt > WEEK_S / 2.0 {
        dt - WEEK_S
    } else if dt < -WEEK_S / 2.0 {
        dt + WEEK_S
    } else {
        dt
    }
}

impl Keplerian {
    /// Eccentric anomaly at `tk` seconds from the reference time (Kepler's equation by
    /// Newton's method to 1e-14 rad, at most 30 steps).
    fn eccentric_anomaly(&self, tk: f64) -> f64 {
        let mu = self.system.mu();
        let a = self.sqrt_a * self.sqrt_a;
        let n = (mu / (a * a * a)).sqrt() + self.delta_n;
        let m = self.m0 + n * tk;
        let mut e_anom = m;
        for _ in 0..30 {
            let d = (e_anom - self.e * e_anom.sin() - m) / (1.0 - self.e * e_anom.cos());
            e_anom -= d;
            if d.abs() < 1e-14 {
                break;
            }
        }
        e_anom
    }

    /// The position (ECEF at `t`) at `tk` from the ephemeris reference time.
    fn position_at(&self, tk: f64) -> [f64; 3] {
        let sys = self.system;
        let a = self.sqrt_a * self.sqrt_a;
        let e_anom = self.eccentric_anomaly(tk);
        let (se, ce) = e_anom.sin_cos();
        let nu = ((1.0 - self.e * self.e).sqrt() * se).atan2(ce - self.e);
        let phi = nu + self.omega;
        let (s2, c2) = (2.0 * phi).sin_cos();
        let u = phi + self.cus * s2 + self.cuc * c2;
        let r = a * (1.0 - self.e * ce) + self.crs * s2 + self.crc * c2;
        let i = self.i0 + self.cis * s2 + self.cic * c2 + self.idot * tk;
        let (x_o, y_o) = (r * u.cos(), r * u.sin());
        let (si, ci) = i.sin_cos();
        let we = sys.omega_e();
        let toe = self.toe.sow;
        if sys == Constellation::BeiDou && beidou_geo(self.prn) {
            // The orbit in the frame in which the node does not turn with the Earth, then
            // -5 deg about x and the Earth's turn since toe (BeiDou ICD 5.2.4.12).
            let om = self.omega0 + self.omega_dot * tk - we * toe;
            let (so, co) = om.sin_cos();
            let g = [x_o * co - y_o * ci * so, x_o * so + y_o * ci * co, y_o * si];
            let (s5, c5) = (-5f64).to_radians().sin_cos();
            let (sz, cz) = (we * tk).sin_cos();
            let y1 = c5 * g[1] + s5 * g[2];
            let z1 = -s5 * g[1] + c5 * g[2];
            [cz * g[0] + sz * y1, -sz * g[0] + cz * y1, z1]
        } else {
            let om = self.omega0 + (self.omega_dot - we) * tk - we * toe;
            let (so, co) = om.sin_cos();
            [x_o * co - y_o * ci * so, x_o * so + y_o * ci * co, y_o * si]
        }
    }

    /// The satellite at the system time `t` (its transmission time): position and
    /// velocity (by a central difference of 1 ms) in the ECEF frame at `t`, and the clock
    /// offset `af0 + af1 dt + af2 dt^2 + F e sqrt(A) sin(E)` (no group delay).
    pub fn state(&self, t: &SystemTime) -> SatelliteState {
        let k = tk(t.diff(&self.toe));
        let p = self.position_at(k);
        let h = 1e-3;
        let (pa, pb) = (self.position_at(k - h), self.position_at(k + h));
        let v = [0, 1, 2].map(|i| (pb[i] - pa[i]) / (2.0 * h));
        let dt = tk(t.diff(&self.toc));
        let e_anom = self.eccentric_anomaly(k);
        let rel = self.system.relativistic_f() * self.e * self.sqrt_a * e_anom.sin();
        let clock = self.af[0] + self.af[1] * dt + self.af[2] * dt * dt + rel;
        SatelliteState {
            position: p,
            velocity: v,
            clock_s: clock,
            clock_drift: self.af[1] + 2.0 * self.af[2] * dt,
        }
    }

    /// The group delay a single-frequency user of the system's first signal removes from
    /// the clock (s): GPS L1 C/A TGD, Galileo E1 BGD(E1, E5b), BeiDou B1I TGD1.
    pub fn first_signal_group_delay(&self) -> f64 {
        match self.system {
            Constellation::Gps => self.group_delay[0],
            Constellation::Galileo => self.group_delay[1],
            Constellation::BeiDou | Constellation::Glonass => self.group_delay[0],
        }
    }
}

/// `r` (ECEF at the transmission time) in the ECEF frame at reception, `tau` seconds later:
/// the Earth turned by `omega_e tau` about z in between.
pub fn sagnac_rotate(r: &[f64; 3], tau: f64, omega_e: f64) -> [f64; 3] {
    let (s, c) = (omega_e * tau).sin_cos();
    [c * r[0] + s * r[1], -s * r[0] + c * r[1], r[2]]
}

/// The ephemeris of `prn` in `ephs` for the system time `t`: the one with the nearest
/// reference time within `max_age_s`, healthy; Galileo's from the I/NAV message where
/// there is one.
pub fn select<'a>(
    ephs: &'a [Keplerian],
    system: Constellation,
    prn: u8,
    t: &SystemTime,
    max_age_s: f64,
) -> Option<&'a Keplerian> {
    ephs.iter()
        .filter(|e| e.system == system && e.prn == prn && e.health == 0.0)
        .filter(|e| system != Constellation::Galileo || (e.data_sources as u32) & 1 == 1)
        .filter(|e| t.diff(&e.toe).abs() <= max_age_s)
        .min_by(|a, b| t.diff(&a.toe).abs().total_cmp(&t.diff(&b.toe).abs()))
}

/// How long an ephemeris is used on either side of its reference time (s), as RTKLIB's
/// `MAXDTOE*`: GPS 2 h, Galileo 4 h, BeiDou 6 h, GLONASS 30 min.
pub fn max_age_s(system: Constellation) -> f64 {
    match system {
        Constellation::Gps => 7200.0,
        Constellation::Galileo => 14_400.0,
        Constellation::BeiDou => 21_600.0,
        Constellation::Glonass => super::glonass::MAX_AGE_S,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The BeiDou C01 record of the Skydel oracle's navigation file (2023-01-08 10:00 BDT).
    fn c01() -> Keplerian {
        Keplerian {
            system: Constellation::BeiDou,
            prn: 1,
            toc: SystemTime {
                week: 888,
                sow: 36000.0,
            },
            af: [9.214836172760e-4, -3.415046023747e-12, 0.0],
            iode: 0.0,
            crs: -7.504218750000e2,
            delta_n: -3.450500870068e-9,
            m0: -3.128609390225,
            cuc: -2.455012872815e-5,
            e: 6.007303018123e-4,
            cus: -4.367902874947e-7,
            sqrt_a: 6.493398075104e3,
            toe: SystemTime {
                week: 888,
                sow: 36000.0,
            },
            cic: -2.202577888966e-7,
            omega0: -5.078638901124e-1,
            cis: -5.681067705154e-8,
            i0: 1.113281097198e-1,
            crc: 1.879687500000e1,
            omega: 2.501810481169,
            omega_dot: 4.585190991609e-9,
            idot: 6.482412875659e-10,
            group_delay: [-4.7e-9, -1e-8],
            health: 0.0,
            data_sources: 0.0,
        }
    }

    #[test]
    fn a_geostationary_satellite_stays_over_its_longitude() {
        let e = c01();
        assert!(beidou_geo(e.prn) && !beidou_geo(6) && beidou_geo(60));
        for dt in [-1800.0, 0.0, 3600.0] {
            let s = e.state(&SystemTime {
                week: 888,
                sow: 36000.0 + dt,
            });
            let [x, y, z] = s.position;
            let lon = y.atan2(x).to_degrees();
            let lat = z.atan2(x.hypot(y)).to_degrees();
            let r = (x * x + y * y + z * z).sqrt();
            let speed = s.velocity.iter().map(|v| v * v).sum::<f64>().sqrt();
            // Within a few degrees of the equator and of 144.6 deg E, at the geostationary
            // radius, nearly at rest in the Earth-fixed frame.
            assert!(lat.abs() < 7.0 && (lon - 144.6).abs() < 1.0, "{lat} {lon}");
            assert!((r - 42_164e3).abs() < 100e3 && speed < 300.0, "{r} {speed}");
        }
    }

    #[test]
    fn time_scales_and_week_crossings() {
        let gps = SystemTime { week: 2244, sow: 5.0 };
        let bdt = SystemTime::from_gps(&gps, Constellation::BeiDou);
        assert_eq!(
            bdt,
            SystemTime {
                week: 887,
                sow: WEEK_S - 9.0
            }
        );
        assert_eq!(bdt.diff(&SystemTime { week: 888, sow: 0.0 }), -9.0);
        assert_eq!(SystemTime::from_gps(&gps, Constellation::Galileo), gps);
        assert_eq!(tk(WEEK_S - 10.0), -10.0);
    }

    #[test]
    fn the_nearest_healthy_ephemeris_is_chosen() {
        let mut a = c01();
        let mut b = c01();
        b.toe.sow = 39600.0;
        let t = SystemTime {
            week: 888,
            sow: 39000.0,
        };
        assert_eq!(
            select(&[a, b], Constellation::BeiDou, 1, &t, 21_600.0).unwrap().toe.sow,
            39600.0
        );
        b.health = 1.0;
        assert_eq!(
            select(&[a, b], Constellation::BeiDou, 1, &t, 21_600.0).unwrap().toe.sow,
            36000.0
        );
        a.toe.sow = 0.0;
        assert!(select(&[a, b], Constellation::BeiDou, 1, &t, 21_600.0).is_none());
    }
}
