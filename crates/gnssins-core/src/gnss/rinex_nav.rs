//! RINEX navigation files: RINEX 3 (RINEX 3.05, Table A8 GPS, A10 Galileo, A13 BeiDou)
//! with the Keplerian records of GPS, Galileo and BeiDou, the records of other systems
//! (SBAS, QZSS, IRNSS) counted and left for their own readers, and GLONASS's state
//! vectors ([`super::glonass`]); and RINEX 2 navigation files of GPS (RINEX 2.11, Table
//! A4: type `N`) and GLONASS (`G`), whose records have the same fields in the same order
//! (an SBAS `H` file has all its records counted).
//!
//! Fields are 19 characters wide (RINEX 3: the first line after the satellite and the
//! epoch at column 23, continuation lines from column 4; RINEX 2: after the number and a
//! two-digit-year epoch at column 22, continuation lines from column 3), Fortran `D`
//! exponents accepted; a blank field is zero. The Klobuchar coefficients come from
//! `IONOSPHERIC CORR` (RINEX 3) or `ION ALPHA` / `ION BETA` (RINEX 2). A refusal names
//! the line.

use super::ephemeris::{Constellation, Keplerian, SystemTime, BDT_WEEK_OFFSET, WEEK_S};
use super::glonass::{self, GlonassEphemeris};
use crate::CoreError;

/// What a navigation file gave.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NavFile {
    /// The Keplerian ephemerides, in file order.
    pub ephemerides: Vec<Keplerian>,
    /// The GLONASS ephemerides, in file order.
    pub glonass: Vec<GlonassEphemeris>,
    /// Records of other systems left out, by their RINEX letter.
    pub skipped: Vec<(char, usize)>,
    /// Klobuchar alpha and beta of the header's `GPSA` / `GPSB` lines, if any.
    pub klobuchar: Option<([f64; 4], [f64; 4])>,
}

fn bad(line: usize, reason: impl Into<String>) -> CoreError {
    CoreError::InvalidParameter {
        name: "rinex_nav",
        reason: format!("line {line}: {}", reason.into()),
    }
}

/// A 19-character number at `start` of `s` (blank: 0).
fn field(s: &str, start: usize, line: usize) -> Result<f64, CoreError> {
    let end = (start + 19).min(s.len());
    let text = s.get(start..end).unwrap_or("").trim();
    if text.is_empty() {
        return Ok(0.0);
    }
    let v: f64 = text
        .replace(['D', 'd'], "E")
        .parse()
        .map_err(|_| bad(line, format!("{text:?} is not a number")))?;
    if !v.is_finite() {
        return Err(bad(line, format!("{text:?} is not finite")));
    }
    Ok(v)
}

/// Days from 1970-01-01 to the civil date (proleptic Gregorian; Hinnant's algorithm).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The calendar date of a day count from 1970-01-01 (the inverse of `days_from_civil`).
fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (if m <= 2 { yoe + era * 400 + 1 } else { yoe + era * 400 }, m, d)
}

/// The calendar date and time of a GPS week and second of week: year, month, day, hour,
/// minute, second.
pub(crate) fn gps_civil(t: &SystemTime) -> (i64, i64, i64, i64, i64, f64) {
    // To the format's 1e-7 s, so that 59.99999999 s is not written as 60 s.
    let sow = (t.sow * 1e7).round() / 1e7;
    let day = (sow / 86_400.0).floor();
    let days = days_from_civil(1980, 1, 6) + i64::from(t.week) * 7 + day as i64;
    let (y, mo, d) = civil_from_days(days);
    let sod = sow - day * 86_400.0;
    let h = (sod / 3600.0).floor();
    let mi = ((sod - h * 3600.0) / 60.0).floor();
    (y, mo, d, h as i64, mi as i64, sod - h * 3600.0 - mi * 60.0)
}

/// The calendar epoch of a record in its system's time as week and seconds of week.
pub(crate) fn civil_epoch(sys: Constellation, y: i64, mo: i64, d: i64, h: i64, mi: i64, s: f64) -> SystemTime {
    // GPS week 0 began 1980-01-06; BeiDou week 0 on 2006-01-01 (GPS week 1356).
    let gps0 = days_from_civil(1980, 1, 6);
    let days = days_from_civil(y, mo, d) - gps0;
    let mut week = days.div_euclid(7) as i32;
    let mut sow = (days.rem_euclid(7) * 86_400 + h * 3600 + mi * 60) as f64 + s;
    if sow >= WEEK_S {
        sow -= WEEK_S;
        week += 1;
    }
    if sys == Constellation::BeiDou {
        // BDT calendar days from its own origin, a Sunday as GPS's.
        week -= BDT_WEEK_OFFSET;
    }
    SystemTime { week, sow }
}

/// The first line of a record: the satellite's number, its epoch (year, month, day,
/// hour, minute, second: RINEX 3's `G01 2023 01 08 10 00 00`, RINEX 2's two-digit year
/// ` 1 05  4  2  2  0  0.0`), and where its values and those of its continuation lines
/// begin.
struct Head {
    prn: u8,
    epoch: (i64, i64, i64, i64, i64, f64),
    first: usize,
    cont: usize,
}

fn head(l: &str, line_no: usize, v2: bool) -> Result<Head, CoreError> {
    let (prn_at, epoch_at, first, cont): ((usize, usize), [usize; 7], usize, usize) = if v2 {
        ((0, 2), [2, 5, 8, 11, 14, 17, 22], 22, 3)
    } else {
        ((1, 3), [4, 9, 12, 15, 18, 21, 24], 23, 4)
    };
    let prn: u8 = l
        .get(prn_at.0..prn_at.1)
        .unwrap_or("")
        .trim()
        .parse()
        .map_err(|_| bad(line_no, "no satellite number"))?;
    let number = |j: usize| -> Result<f64, CoreError> {
        l.get(epoch_at[j]..epoch_at[j + 1] - usize::from(!v2))
            .unwrap_or("")
            .trim()
            .parse()
            .map_err(|_| bad(line_no, "the epoch is not a date"))
    };
    let int = |j: usize| number(j).map(|v| v as i64);
    let mut y = int(0)?;
    if v2 {
        // Two digits: 80-99 the 1900s, 00-79 the 2000s (RINEX 2.11, 6.5).
        y += if y >= 80 { 1900 } else { 2000 };
    }
    let (mo, d, h, mi) = (int(1)?, int(2)?, int(3)?, int(4)?);
    let sec = if v2 { number(5)? } else { int(5)? as f64 };
    if !((1..=12).contains(&mo) && (1..=31).contains(&d) && (0..24).contains(&h) && (0..60).contains(&mi) && sec < 61.0)
    {
        return Err(bad(line_no, "the epoch is not a date"));
    }
    Ok(Head {
        prn,
        epoch: (y, mo, d, h, mi, sec),
        first,
        cont,
    })
}

/// A GLONASS record (its four lines, the first at line `line_no`): the epoch (UTC(SU))
/// to GPS time, km to m.
fn glonass_record(l: &[&str], line_no: usize, v2: bool) -> Result<GlonassEphemeris, CoreError> {
    let Head {
        prn: slot,
        epoch: (y, mo, d, h, mi, sec),
        first,
        cont,
    } = head(l[0], line_no, v2)?;
    let utc = civil_epoch(Constellation::Gps, y, mo, d, h, mi, sec);
    let toe = glonass::after(&utc, glonass::gps_minus_utc(days_from_civil(y, mo, d)));
    let f = |row: usize, c: usize| {
        let (s, at) = if row == 0 {
            (l[0], first + 19 * c)
        } else {
            (l[row], cont + 19 * c)
        };
        field(s, at, line_no + row)
    };
    let km = |row: usize, c: usize| f(row, c).map(|v| v * 1e3);
    Ok(GlonassEphemeris {
        slot,
        toe,
        clock_bias: f(0, 0)?,
        gamma: f(0, 1)?,
        position: [km(1, 0)?, km(2, 0)?, km(3, 0)?],
        velocity: [km(1, 1)?, km(2, 1)?, km(3, 1)?],
        acceleration: [km(1, 2)?, km(2, 2)?, km(3, 2)?],
        health: f(1, 3)?,
        channel: f(2, 3)? as i8,
    })
}

/// Reads a RINEX 3 or RINEX 2 navigation file's text.
///
/// # Errors
/// A version below 2, a record cut short, a field that is not a number (naming the line).
pub fn parse(text: &str) -> Result<NavFile, CoreError> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = NavFile::default();
    let mut k = 0;
    let mut alpha = None;
    let mut beta = None;
    // RINEX 2: the letter of the file's one system (`N` GPS), else None.
    let mut v2 = None;
    // Header.
    loop {
        let Some(l) = lines.get(k) else {
            return Err(bad(k, "no END OF HEADER"));
        };
        let label = l.get(60..).unwrap_or("").trim();
        if k == 0 {
            let version: f64 = l.get(0..9).unwrap_or("").trim().parse().unwrap_or(0.0);
            if label != "RINEX VERSION / TYPE" || !(version >= 2.0) {
                return Err(bad(1, "not a RINEX navigation file (RINEX VERSION / TYPE)"));
            }
            if version < 3.0 {
                v2 = Some(l.get(20..21).unwrap_or(" ").chars().next().unwrap_or(' '));
            }
        }
        if label == "ION ALPHA" || label == "ION BETA" {
            let v = [2, 14, 26, 38].map(|c| l.get(c..c + 12).unwrap_or("").trim().replace(['D', 'd'], "E"));
            let nums: Option<Vec<f64>> = v.iter().map(|s| s.parse().ok()).collect();
            let nums = nums.ok_or_else(|| bad(k + 1, format!("{label}: not four numbers")))?;
            let arr = Some([nums[0], nums[1], nums[2], nums[3]]);
            if label == "ION ALPHA" {
                alpha = arr;
            } else {
                beta = arr;
            }
        }
        if label == "IONOSPHERIC CORR" {
            let v = [5, 17, 29, 41].map(|c| l.get(c..c + 12).unwrap_or("").trim().replace('D', "E"));
            let nums: Option<Vec<f64>> = v.iter().map(|s| s.parse().ok()).collect();
            let nums = nums.ok_or_else(|| bad(k + 1, "IONOSPHERIC CORR: not four numbers"))?;
            let arr = [nums[0], nums[1], nums[2], nums[3]];
            if l.starts_with("GPSA") {
                alpha = Some(arr);
            } else if l.starts_with("GPSB") {
                beta = Some(arr);
            }
        }
        k += 1;
        if label == "END OF HEADER" {
            break;
        }
    }
    if let (Some(a), Some(b)) = (alpha, beta) {
        out.klobuchar = Some((a, b));
    }
    while k < lines.len() {
        let l = lines[k];
        if l.trim().is_empty() {
            k += 1;
            continue;
        }
        // RINEX 2 records are of the file's system: GPS (`N`), GLONASS (`G`), SBAS (`H`).
        let letter = match v2 {
            None => l.chars().next().unwrap_or(' '),
            Some('N') => 'G',
            Some('G') => 'R',
            Some('H') => 'S',
            Some(other) => other,
        };
        let system = Constellation::from_letter(letter);
        // GLONASS and SBAS records have 3 continuation lines, the others 7.
        let rest = if matches!(letter, 'R' | 'S') { 3 } else { 7 };
        if k + rest >= lines.len() {
            return Err(bad(k + 1, "record cut short"));
        }
        if letter == 'R' {
            out.glonass
                .push(glonass_record(&lines[k..=k + 3], k + 1, v2.is_some())?);
            k += rest + 1;
            continue;
        }
        let Some(system) = system else {
            match out.skipped.iter_mut().find(|(c, _)| *c == letter) {
                Some((_, n)) => *n += 1,
                None => out.skipped.push((letter, 1)),
            }
            k += rest + 1;
            continue;
        };
        let line_no = k + 1;
        let Head {
            prn,
            epoch: (y, mo, d, h, mi, s),
            first,
            cont,
        } = head(l, line_no, v2.is_some())?;
        let toc = civil_epoch(system, y, mo, d, h, mi, s);
        let mut v = [0.0; 31];
        for (j, x) in v.iter_mut().enumerate().take(3) {
            *x = field(l, first + 19 * j, line_no)?;
        }
        for row in 1..=7 {
            let cl = lines[k + row];
            for c in 0..4 {
                let idx = 3 + 4 * (row - 1) + c;
                if idx < v.len() {
                    *v.get_mut(idx).expect("in range") = field(cl, cont + 19 * c, k + row + 1)?;
                }
            }
        }
        let week = v[21] as i32;
        let e = Keplerian {
            system,
            prn,
            toc,
            af: [v[0], v[1], v[2]],
            iode: v[3],
            crs: v[4],
            delta_n: v[5],
            m0: v[6],
            cuc: v[7],
            e: v[8],
            cus: v[9],
            sqrt_a: v[10],
            toe: SystemTime { week, sow: v[11] },
            cic: v[12],
            omega0: v[13],
            cis: v[14],
            i0: v[15],
            crc: v[16],
            omega: v[17],
            omega_dot: v[18],
            idot: v[19],
            data_sources: if system == Constellation::Galileo { v[20] } else { 0.0 },
            health: v[24],
            group_delay: match system {
                // GLONASS's records are read above.
                Constellation::Gps | Constellation::Glonass => [v[25], 0.0],
                Constellation::Galileo | Constellation::BeiDou => [v[25], v[26]],
            },
        };
        if !(e.sqrt_a > 0.0 && (0.0..1.0).contains(&e.e)) {
            return Err(bad(
                line_no,
                "sqrt(A) must be positive and the eccentricity within 0 .. 1",
            ));
        }
        out.ephemerides.push(e);
        k += rest + 1;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A RINEX 2.10 GPS navigation file's header and first record (GSI's 0759, 2005-04-02,
    /// as RTKLIB's test data has it).
    const RINEX2: &str = "     2.10           N: GPS NAV DATA                         RINEX VERSION / TYPE
    1.1180D-08  1.4900D-08 -5.9600D-08 -5.9600D-08          ION ALPHA
    8.8060D+04  1.6380D+04 -1.9660D+05 -1.3110D+05          ION BETA
                                                            END OF HEADER
 1 05  4  2  2  0  0.0 3.966595977540D-04 1.705302565820D-12 0.000000000000D+00
    1.400000000000D+02-5.218750000000D+01 4.026596389650D-09 2.871534990340D+00
   -2.676621079440D-06 5.957618006510D-03 4.174187779430D-06 5.153636478420D+03
    5.256000000000D+05 1.061707735060D-07-2.493184817740D+00-9.313225746150D-08
    9.833919144490D-01 3.093750000000D+02-1.650496813270D+00-7.889971342930D-09
   -8.571785642400D-12 1.000000000000D+00 1.316000000000D+03 0.000000000000D+00
    1.000000000000D+00 0.000000000000D+00-3.259629011150D-09 3.960000000000D+02
    5.195760000000D+05
";

    #[test]
    fn a_rinex_2_gps_record_reads_as_a_rinex_3_one() {
        let f = parse(RINEX2).unwrap();
        let (a, b) = f.klobuchar.unwrap();
        assert_eq!(a, [1.118e-8, 1.49e-8, -5.96e-8, -5.96e-8]);
        assert_eq!(b, [8.806e4, 1.638e4, -1.966e5, -1.311e5]);
        let [e] = f.ephemerides.as_slice() else {
            panic!("{} records", f.ephemerides.len())
        };
        assert_eq!((e.system, e.prn), (Constellation::Gps, 1));
        // 2005-04-02 02:00 GPST: week 1316, Saturday 02:00 = 525 600 s, the toe's.
        assert_eq!(
            e.toc,
            SystemTime {
                week: 1316,
                sow: 525_600.0
            }
        );
        assert_eq!(
            e.toe,
            SystemTime {
                week: 1316,
                sow: 525_600.0
            }
        );
        assert_eq!(e.af, [3.966595977540e-4, 1.705302565820e-12, 0.0]);
        assert_eq!((e.iode, e.sqrt_a, e.e), (140.0, 5.153636478420e3, 5.957618006510e-3));
        assert_eq!(
            (e.omega_dot, e.idot, e.health),
            (-7.889971342930e-9, -8.571785642400e-12, 0.0)
        );
        assert_eq!(e.group_delay, [-3.259629011150e-9, 0.0]);
        // A RINEX 2 GLONASS file: its records counted, none read.
        let glo = "     2.10           G: GLONASS NAV DATA                     RINEX VERSION / TYPE
                                                            END OF HEADER
 1 05  4  2  0 15  0.0 1.000000000000D-04 0.000000000000D+00 0.000000000000D+00
    1.000000000000D+04 0.000000000000D+00 0.000000000000D+00 0.000000000000D+00
    1.000000000000D+04 0.000000000000D+00 0.000000000000D+00 1.000000000000D+00
    1.000000000000D+04 0.000000000000D+00 0.000000000000D+00 0.000000000000D+00
";
        let g = parse(glo).unwrap();
        assert!(g.ephemerides.is_empty() && g.skipped.is_empty());
        let r = g.glonass[0];
        // 2005-04-02 00:15 UTC is 00:15:13 GPST (13 leap seconds then), Saturday.
        assert_eq!(
            (r.slot, r.toe),
            (
                1,
                SystemTime {
                    week: 1316,
                    sow: 6.0 * 86_400.0 + 900.0 + 13.0
                }
            )
        );
        assert_eq!((r.position[0], r.channel, r.clock_bias), (1.0e7, 1, 1.0e-4));
    }

    const HEADER: &str = "     3.04           N: GNSS NAV DATA    M: MIXED            RINEX VERSION / TYPE
GPSA   4.6570D-09  1.4900D-08 -5.9600D-08 -1.1920D-07       IONOSPHERIC CORR
GPSB   8.1920D+04  8.1920D+04 -6.5540D+04 -5.2430D+05       IONOSPHERIC CORR
                                                            END OF HEADER
";
    const G01: &str = "G01 2023 01 08 10 00 00 2.268739044666E-04-4.774847184308E-12 0.000000000000E+00
     2.000000000000E+00 4.684375000000E+01 4.114099940205E-09-9.548443013955E-01
     2.561137080193E-06 1.217794988770E-02 1.572072505951E-06 5.153651281357E+03
     3.600000000000E+04 9.685754776001E-08-1.509330417236E+00 2.831220626831E-07
     9.889942806558E-01 3.624375000000E+02 9.377089341753E-01-8.193912737927E-09
     2.285809498855E-11 1.000000000000E+00 2.244000000000E+03 1.000000000000E+00
     2.000000000000E+00 0.000000000000E+00 4.656612873077E-09 2.000000000000E+00
     9.999000000000E+08 4.000000000000E+00
";
    /// The Skydel file's R01 (RINEX 3.03).
    const R01: &str = "R01 2023 01 08 09 45 00 2.088118344545E-05 0.000000000000E+00 3.423000000000E+04
     8.191641601562E+03-1.688965797424E+00 3.725290298462E-09 0.000000000000E+00
     1.738382373047E+04-1.560025215149E+00 2.793967723846E-09 1.000000000000E+00
    -1.677872900391E+04-2.440091133118E+00-9.313225746155E-10 0.000000000000E+00
";

    #[test]
    fn a_mixed_file_gives_its_keplerian_records_and_counts_the_others() {
        let f = parse(&format!("{HEADER}{R01}{G01}")).unwrap();
        assert!(f.skipped.is_empty() && f.glonass.len() == 1);
        let r = f.glonass[0];
        // 09:45 UTC is 09:45:18 GPST: Sunday, 35 118 s of week 2244.
        assert_eq!((r.slot, r.channel, r.health), (1, 1, 0.0));
        assert_eq!(
            r.toe,
            SystemTime {
                week: 2244,
                sow: 35_118.0
            }
        );
        assert_eq!(
            (r.clock_bias, r.position[0], r.velocity[2]),
            (2.088118344545e-5, 8.191641601562e6, -2.440091133118e3)
        );
        assert_eq!(r.acceleration[1], 2.793967723846e-9 * 1e3);
        assert_eq!(f.ephemerides.len(), 1);
        let e = f.ephemerides[0];
        assert_eq!((e.system, e.prn), (Constellation::Gps, 1));
        // 2023-01-08 10:00 is Sunday of GPS week 2244, 36000 s.
        assert_eq!(
            e.toc,
            SystemTime {
                week: 2244,
                sow: 36000.0
            }
        );
        assert_eq!(
            e.toe,
            SystemTime {
                week: 2244,
                sow: 36000.0
            }
        );
        assert_eq!(e.af, [2.268739044666e-4, -4.774847184308e-12, 0.0]);
        assert_eq!(
            (e.sqrt_a, e.e, e.idot),
            (5.153651281357e3, 1.217794988770e-2, 2.285809498855e-11)
        );
        assert_eq!(e.group_delay[0], 4.656612873077e-9);
        let (a, b) = f.klobuchar.unwrap();
        assert_eq!((a[0], b[3]), (4.657e-9, -5.243e5));
    }

    #[test]
    fn broken_records_are_refused_naming_their_line() {
        let cut: String = G01.lines().take(5).map(|l| format!("{l}\n")).collect();
        let e = parse(&format!("{HEADER}{cut}")).unwrap_err().to_string();
        assert!(e.contains("line 5: record cut short"), "{e}");
        let bad = G01.replace("5.153651281357E+03", "5.15365128x357E+03");
        let e = parse(&format!("{HEADER}{bad}")).unwrap_err().to_string();
        assert!(e.contains("line 7:") && e.contains("not a number"), "{e}");
        let e = parse(&G01.replace("2023 01 08", "2023 13 08")).unwrap_err().to_string();
        assert!(e.contains("line 1: not a RINEX navigation file"), "{e}");
        let e = parse(&format!("{HEADER}{}", G01.replace("2023 01 08", "2023 13 08")))
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 5: the epoch is not a date"), "{e}");
    }
}
