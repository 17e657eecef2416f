//! RINEX 3 observation files (RINEX 3.05, section 5.2 and Table A2-A3): the header's
//! observation types per system, its approximate position, and per epoch every
//! satellite's observations (pseudorange `C`, carrier phase `L`, Doppler `D`, signal
//! strength `S`) with their loss-of-lock and strength indicators.
//!
//! An epoch line is `> yyyy mm dd hh mm ss.sssssss  f nnn`; flags 0 (fine) and 1 (a power
//! failure before it) carry observations; event records (flags 2-5, their `nnn` header
//! lines) and cycle-slip records (flag 6, their `nnn` satellite lines) are skipped and
//! counted. A satellite line is its system letter and number, then one field of 16
//! characters per type of its system's list: `F14.3`, the loss-of-lock indicator, the
//! signal strength (blank: not observed). Times are GPS time (the header's time system);
//! a file in another time system is refused. A refusal names the line.

use super::ephemeris::{Constellation, SystemTime};
use super::rinex_nav::{civil_epoch, gps_civil};
use crate::CoreError;

/// One observation type of a system (`C1C`, `L1C`, ...).
pub type ObsCode = [u8; 3];

/// What an observation file gave.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ObsFile {
    /// The observation types of each system, in the order of the satellite lines.
    pub types: Vec<(char, Vec<ObsCode>)>,
    /// The header's approximate receiver position (ECEF, m), if given.
    pub approx_position: Option<[f64; 3]>,
    /// The epochs with observations, in file order.
    pub epochs: Vec<ObsEpoch>,
    /// Event and cycle-slip records skipped.
    pub skipped_records: usize,
    /// GLONASS slots and their FDMA channels from `GLONASS SLOT / FRQ #`, if given.
    pub glonass_channels: Vec<(u8, i8)>,
}

/// The observations of one epoch.
#[derive(Debug, Clone, PartialEq)]
pub struct ObsEpoch {
    /// Reception time (GPS).
    pub time: SystemTime,
    /// The epoch flag (0, or 1 after a power failure).
    pub flag: u8,
    /// Every satellite's observations.
    pub satellites: Vec<SatObs>,
}

/// One satellite's observations at an epoch, by the index of its system's types.
#[derive(Debug, Clone, PartialEq)]
pub struct SatObs {
    /// The system letter (`G`, `E`, `C`, `R`, `J`, `S`, `I`).
    pub system: char,
    /// Satellite number.
    pub prn: u8,
    /// Per observation type: the value, its loss-of-lock indicator and signal strength.
    pub values: Vec<Option<Observation>>,
}

/// One observed value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Metres (C), cycles (L), Hz (D), dB-Hz (S).
    pub value: f64,
    /// Loss-of-lock indicator (bit 0: a cycle slip possible), 0 if blank.
    pub lli: u8,
    /// Signal strength 1-9, 0 if blank.
    pub ssi: u8,
}

impl ObsFile {
    /// The index of `code` in the types of `system`, if observed.
    pub fn index(&self, system: char, code: &str) -> Option<usize> {
        let (_, types) = self.types.iter().find(|(s, _)| *s == system)?;
        types.iter().position(|t| t == code.as_bytes())
    }
}

impl SatObs {
    /// The constellation of a system this core computes orbits for.
    pub fn constellation(&self) -> Option<Constellation> {
        Constellation::from_letter(self.system)
    }
}

fn bad(line: usize, reason: impl Into<String>) -> CoreError {
    CoreError::InvalidParameter {
        name: "rinex_obs",
        reason: format!("line {line}: {}", reason.into()),
    }
}

/// Columns `a..b` of `s`, trimmed ("" where the line is shorter).
fn cols(s: &str, a: usize, b: usize) -> &str {
    s.get(a.min(s.len())..b.min(s.len())).unwrap_or("").trim()
}

fn number<T: std::str::FromStr>(s: &str, a: usize, b: usize, line: usize, what: &str) -> Result<T, CoreError> {
    let text = cols(s, a, b);
    text.parse()
        .map_err(|_| bad(line, format!("{what}: {text:?} is not a number")))
}

/// Reads a RINEX 3 observation file's text.
///
/// # Errors
/// A version below 3, a time system other than GPS, an observation type list cut short,
/// an epoch or observation that is not a number, a satellite line of a system without
/// types, a file without END OF HEADER (each naming the line).
pub fn parse(text: &str) -> Result<ObsFile, CoreError> {
    let mut out = ObsFile::default();
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim_end_matches('\r')));
    // Header.
    let mut pending: Option<(char, usize)> = None;
    let mut ended = false;
    for (n, l) in lines.by_ref() {
        let label = cols(l, 60, 80);
        match label {
            "RINEX VERSION / TYPE" => {
                let v: f64 = number(l, 0, 9, n, "version")?;
                if v < 3.0 {
                    return Err(bad(n, format!("RINEX {v}: version 3 is read")));
                }
                if cols(l, 20, 21) != "O" {
                    return Err(bad(n, "not an observation file"));
                }
            }
            "APPROX POSITION XYZ" => {
                let p = [0, 1, 2].map(|i| number::<f64>(l, 14 * i, 14 * i + 14, n, "approx position"));
                if let [Ok(x), Ok(y), Ok(z)] = p {
                    out.approx_position = Some([x, y, z]).filter(|p| p.iter().any(|v| *v != 0.0));
                }
            }
            "SYS / # / OBS TYPES" => {
                let (sys, count) = match pending {
                    Some(p) => p,
                    None => {
                        let sys = l
                            .chars()
                            .next()
                            .filter(|c| c.is_ascii_uppercase())
                            .ok_or_else(|| bad(n, "no system letter"))?;
                        let count: usize = number(l, 3, 6, n, "number of types")?;
                        out.types.push((sys, Vec::with_capacity(count)));
                        (sys, count)
                    }
                };
                let types = &mut out.types.last_mut().expect("pushed above").1;
                for k in 0..13 {
                    if types.len() == count {
                        break;
                    }
                    let t = cols(l, 7 + 4 * k, 10 + 4 * k);
                    let code: ObsCode = t
                        .as_bytes()
                        .try_into()
                        .map_err(|_| bad(n, format!("{sys}: observation type {t:?}")))?;
                    types.push(code);
                }
                pending = (types.len() < count).then_some((sys, count));
            }
            "GLONASS SLOT / FRQ #" => {
                // Up to 8 entries of `A1,I2,1X,I2,1X` from column 4 a line.
                for k in 0..8 {
                    let slot = cols(l, 5 + 7 * k, 7 + 7 * k);
                    if cols(l, 4 + 7 * k, 5 + 7 * k) != "R" || slot.is_empty() {
                        break;
                    }
                    let slot: u8 = number(l, 5 + 7 * k, 7 + 7 * k, n, "GLONASS slot")?;
                    let channel: i8 = number(l, 8 + 7 * k, 10 + 7 * k, n, "GLONASS channel")?;
                    out.glonass_channels.push((slot, channel));
                }
            }
            "TIME OF FIRST OBS" => {
                let system = cols(l, 48, 51);
                if !(system.is_empty() || system == "GPS") {
                    return Err(bad(n, format!("time system {system}: GPS time is read")));
                }
            }
            "END OF HEADER" => {
                ended = true;
                break;
            }
            _ => {}
        }
    }
    if !ended {
        return Err(bad(text.lines().count(), "no END OF HEADER"));
    }
    if let Some((sys, count)) = pending {
        return Err(bad(
            0,
            format!("{sys}: {count} observation types announced, fewer listed"),
        ));
    }
    // Epochs.
    while let Some((n, l)) = lines.next() {
        if l.trim().is_empty() {
            continue;
        }
        if !l.starts_with('>') {
            return Err(bad(n, "an epoch line (starting with '>') expected"));
        }
        let flag: u8 = number(l, 31, 32, n, "epoch flag")?;
        let count: usize = number(l, 32, 35, n, "number of satellites")?;
        if flag > 1 {
            // Event (header lines follow) or cycle-slip records: skipped.
            for _ in 0..count {
                lines.next().ok_or_else(|| bad(n, "the record's lines are missing"))?;
            }
            out.skipped_records += 1;
            continue;
        }
        let y: i64 = number(l, 2, 6, n, "year")?;
        let mo: i64 = number(l, 7, 9, n, "month")?;
        let d: i64 = number(l, 10, 12, n, "day")?;
        let h: i64 = number(l, 13, 15, n, "hour")?;
        let mi: i64 = number(l, 16, 18, n, "minute")?;
        let s: f64 = number(l, 18, 29, n, "second")?;
        if !((1..=12).contains(&mo)
            && (1..=31).contains(&d)
            && (0..24).contains(&h)
            && (0..60).contains(&mi)
            && (0.0..61.0).contains(&s))
        {
            return Err(bad(n, "the epoch's date or time is out of range"));
        }
        let mut satellites = Vec::with_capacity(count);
        for _ in 0..count {
            let (m, sl) = lines
                .next()
                .ok_or_else(|| bad(n, format!("{count} satellites announced, the file ends")))?;
            let system = sl.chars().next().ok_or_else(|| bad(m, "an empty satellite line"))?;
            let prn: u8 = number(sl, 1, 3, m, "satellite number")?;
            let Some((_, types)) = out.types.iter().find(|(s, _)| *s == system) else {
                return Err(bad(m, format!("system {system}: no observation types in the header")));
            };
            let mut values = Vec::with_capacity(types.len());
            for k in 0..types.len() {
                let a = 3 + 16 * k;
                let v = cols(sl, a, a + 14);
                if v.is_empty() {
                    values.push(None);
                    continue;
                }
                let value: f64 = v.parse().map_err(|_| bad(m, format!("{v:?} is not a number")))?;
                if !value.is_finite() {
                    return Err(bad(m, format!("{v:?} is not finite")));
                }
                let digit = |c: usize| cols(sl, c, c + 1).parse::<u8>().unwrap_or(0);
                values.push(Some(Observation {
                    value,
                    lli: digit(a + 14),
                    ssi: digit(a + 15),
                }));
            }
            satellites.push(SatObs { system, prn, values });
        }
        out.epochs.push(ObsEpoch {
            time: civil_epoch(Constellation::Gps, y, mo, d, h, mi, s),
            flag,
            satellites,
        });
    }
    Ok(out)
}

/// A header line: `text` in columns 1-60, `label` in 61-80.
fn header_line(out: &mut String, text: &str, label: &str) {
    out.push_str(&format!("{text:<60}{label:<20}\n"));
}

/// The RINEX 3.04 text of `obs` (GPS time): a header with the program and marker names,
/// `comments` (a line each, cut at 60 characters), the types of each system and the approximate position, then every epoch (`F14.3` values, loss-of-lock and strength
/// digits, blank where not observed). [`parse`] reads it back to the same values, to the
/// 1e-3 of the format.
pub fn write(obs: &ObsFile, program: &str, marker: &str, comments: &[String]) -> String {
    let mut out = String::new();
    header_line(
        &mut out,
        &format!("{:>9}{:11}{:<20}{:<20}", "3.04", "", "OBSERVATION DATA", "M"),
        "RINEX VERSION / TYPE",
    );
    header_line(
        &mut out,
        &format!("{:<20}{:<20}{:<20}", program, "gnssins", ""),
        "PGM / RUN BY / DATE",
    );
    for c in comments {
        header_line(&mut out, &c.chars().take(60).collect::<String>(), "COMMENT");
    }
    header_line(&mut out, marker, "MARKER NAME");
    let p = obs.approx_position.unwrap_or([0.0; 3]);
    header_line(
        &mut out,
        &format!("{:14.4}{:14.4}{:14.4}", p[0], p[1], p[2]),
        "APPROX POSITION XYZ",
    );
    for (sys, types) in &obs.types {
        for (k, chunk) in types.chunks(13).enumerate() {
            let codes: String = chunk
                .iter()
                .map(|c| format!(" {}", String::from_utf8_lossy(c)))
                .collect();
            let head = if k == 0 {
                format!("{sys}  {:3}", types.len())
            } else {
                " ".repeat(6)
            };
            header_line(&mut out, &format!("{head}{codes}"), "SYS / # / OBS TYPES");
        }
    }
    if let Some(e) = obs.epochs.first() {
        let (y, mo, d, h, mi, s) = gps_civil(&e.time);
        header_line(
            &mut out,
            &format!("{y:6}{mo:6}{d:6}{h:6}{mi:6}{s:13.7}     GPS"),
            "TIME OF FIRST OBS",
        );
    }
    if obs.types.iter().any(|(s, _)| *s == 'R') {
        // RINEX 3.04 asks for both with GLONASS: the channels, and no phase bias.
        let n = obs.glonass_channels.len();
        for (k, chunk) in obs.glonass_channels.chunks(8).enumerate() {
            let head = if k == 0 { format!("{n:3} ") } else { " ".repeat(4) };
            let body: String = chunk.iter().map(|(s, c)| format!("R{s:02} {c:2} ")).collect();
            header_line(&mut out, &format!("{head}{body}"), "GLONASS SLOT / FRQ #");
        }
        if n == 0 {
            header_line(&mut out, "  0", "GLONASS SLOT / FRQ #");
        }
        header_line(
            &mut out,
            " C1C    0.000 C1P    0.000 C2C    0.000 C2P    0.000",
            "GLONASS COD/PHS/BIS",
        );
    }
    header_line(&mut out, "", "END OF HEADER");
    for e in &obs.epochs {
        let (y, mo, d, h, mi, s) = gps_civil(&e.time);
        out.push_str(&format!(
            "> {y:4} {mo:02} {d:02} {h:02} {mi:02}{s:11.7}  {}{:3}\n",
            e.flag,
            e.satellites.len()
        ));
        for so in &e.satellites {
            let mut line = format!("{}{:02}", so.system, so.prn);
            for v in &so.values {
                match v {
                    Some(o) => {
                        let digit = |d: u8| if d == 0 { ' ' } else { char::from(b'0' + d.min(9)) };
                        line.push_str(&format!("{:14.3}{}{}", o.value, digit(o.lli), digit(o.ssi)));
                    }
                    None => line.push_str(&" ".repeat(16)),
                }
            }
            out.push_str(line.trim_end());
            out.push('\n');
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "     3.04           O                   M                   RINEX VERSION / TYPE
  4000000.0000  1000000.0000  4800000.0000                  APPROX POSITION XYZ
G    4 C1C L1C D1C S1C                                      SYS / # / OBS TYPES
E   14 C1X L1X D1X S1X C5X L5X D5X S5X C7X L7X D7X S7X C8X  SYS / # / OBS TYPES
       L8X                                                  SYS / # / OBS TYPES
  2023     1     8     9    59    0.5000000     GPS         TIME OF FIRST OBS
                                                            END OF HEADER
";

    /// A satellite line: `F14.3`, loss of lock and strength per field (None: blank).
    fn sat(id: &str, fields: &[Option<(f64, u8, u8)>]) -> String {
        let mut l = id.to_string();
        for f in fields {
            match f {
                None => l.push_str(&" ".repeat(16)),
                Some((v, lli, ssi)) => {
                    let d = |x: u8| if x == 0 { ' ' } else { char::from(b'0' + x) };
                    l.push_str(&format!("{v:14.3}{}{}", d(*lli), d(*ssi)));
                }
            }
        }
        l.trim_end().to_string()
    }

    #[test]
    fn epochs_satellites_and_their_fields_are_read() {
        let mut e11 = vec![None; 14];
        e11[0] = Some((23_000_000.456, 0, 0));
        e11[1] = Some((120_000_000.123, 1, 0));
        e11[13] = Some((99.125, 0, 0));
        let text = format!(
            "{HEADER}> 2023 01 08 10 00  0.0000000  0  2\n{}\n{}\n\
             > 2023 01 08 10 00  0.5000000  3  1\n{:60}COMMENT\n\
             > 2023 01 08 10 00  1.0000000  0  1\n{}\n",
            sat(
                "G05",
                &[
                    Some((21_000_000.123, 0, 7)),
                    Some((110_355_000.556, 1, 1)),
                    Some((-1234.5, 0, 0)),
                    Some((45.0, 0, 0))
                ]
            ),
            sat("E11", &e11),
            "",
            sat("G05", &[Some((21_000_001.0, 0, 0))]),
        );
        let f = parse(&text).unwrap();
        assert_eq!(f.approx_position, Some([4e6, 1e6, 4.8e6]));
        assert_eq!(f.types[1].1.len(), 14);
        assert_eq!(f.index('E', "L8X"), Some(13));
        assert_eq!(f.index('G', "L2W"), None);
        assert_eq!((f.epochs.len(), f.skipped_records), (2, 1));
        let e = &f.epochs[0];
        // 2023-01-08 is the Sunday that starts GPS week 2244.
        assert_eq!((e.time.week, e.time.sow), (2244, 36_000.0));
        let g = &e.satellites[0];
        assert_eq!((g.system, g.prn), ('G', 5));
        let c = g.values[0].unwrap();
        assert_eq!((c.value, c.lli, c.ssi), (21_000_000.123, 0, 7));
        let l = g.values[1].unwrap();
        assert_eq!((l.value, l.lli, l.ssi), (110_355_000.556, 1, 1));
        assert_eq!(g.values[2].unwrap().value, -1234.5);
        let s = &e.satellites[1];
        assert_eq!(s.values[1].unwrap().lli, 1);
        assert!(s.values[2].is_none() && s.values[12].is_none());
        assert_eq!(s.values[13].unwrap().value, 99.125);
        assert_eq!(f.epochs[1].time.sow, 36_001.0);
        assert!(f.epochs[1].satellites[0].values[1].is_none());
        // A line of the simulator's file: four decimals in the phase's field are its
        // value and a loss-of-lock indicator of 0.
        let real = "C01  39013869.978   205019216.0760         27.280          38.917";
        let c = HEADER.replace(
                "E   14 C1X L1X D1X S1X C5X L5X D5X S5X C7X L7X D7X S7X C8X  SYS / # / OBS TYPES\n       L8X                                                  SYS / # / OBS TYPES",
                "C    4 C1X L1X D1X S1X                                      SYS / # / OBS TYPES"
            ) + "> 2023 01 08 10 00  0.0000000  0  1\n" + real + "\n";
        let f = parse(&c).unwrap();
        let v: Vec<f64> = f.epochs[0].satellites[0]
            .values
            .iter()
            .map(|o| o.unwrap().value)
            .collect();
        assert_eq!(v, vec![39_013_869.978, 205_019_216.076, 27.28, 38.917]);
    }

    #[test]
    fn written_files_read_back() {
        let ob = |value: f64, lli: u8, ssi: u8| Some(Observation { value, lli, ssi });
        let types = vec![
            ('G', vec![*b"C1C", *b"L1C", *b"D1C", *b"S1C"]),
            ('E', (0..15).map(|k| [b'C', b'1' + (k % 8) as u8, b'X']).collect()),
            ('R', vec![*b"C1C", *b"L1C", *b"D1C", *b"S1C"]),
        ];
        let epochs: Vec<ObsEpoch> = [(2244, 36_600.2), (2244, 86_399.9999999), (2245, 0.0)]
            .iter()
            .map(|&(week, sow)| ObsEpoch {
                time: SystemTime { week, sow },
                flag: 0,
                satellites: vec![
                    SatObs {
                        system: 'G',
                        prn: 5,
                        values: vec![ob(21_345_678.123, 0, 7), None, ob(-1234.567, 1, 0), ob(45.25, 0, 0)],
                    },
                    SatObs {
                        system: 'E',
                        prn: 12,
                        values: (0..15)
                            .map(|k| if k % 2 == 0 { ob(1e7 + f64::from(k), 0, 0) } else { None })
                            .collect(),
                    },
                ],
            })
            .collect();
        let obs = ObsFile {
            types,
            approx_position: Some([4_194_423.0, 1_162_702.5, 4_647_245.25]),
            epochs,
            skipped_records: 0,
            // Two lines of them, channels of both signs.
            glonass_channels: (1..=10).map(|s: u8| (s, s as i8 - 7)).collect(),
        };
        let back = parse(&write(&obs, "test", "TEST", &["a comment".to_string()])).unwrap();
        assert_eq!(back.types, obs.types);
        assert_eq!(back.glonass_channels, obs.glonass_channels);
        assert_eq!(back.approx_position, obs.approx_position);
        assert_eq!(back.epochs.len(), 3);
        for (a, b) in back.epochs.iter().zip(&obs.epochs) {
            assert_eq!(a.time.week, b.time.week);
            assert!((a.time.sow - b.time.sow).abs() < 1e-6, "{:?} {:?}", a.time, b.time);
            for (sa, sb) in a.satellites.iter().zip(&b.satellites) {
                assert_eq!((sa.system, sa.prn), (sb.system, sb.prn));
                for (va, vb) in sa.values.iter().zip(&sb.values) {
                    match (va, vb) {
                        (Some(x), Some(y)) => {
                            assert!((x.value - y.value).abs() < 5e-4);
                            assert_eq!((x.lli, x.ssi), (y.lli, y.ssi));
                        }
                        (None, None) => {}
                        _ => panic!("{va:?} != {vb:?}"),
                    }
                }
            }
        }
    }

    #[test]
    fn broken_files_are_refused_naming_the_line() {
        let cases = [
            (
                format!("{HEADER}> 2023 01 08 10 00  0.0000000  0  2\nG05  21000000.123\n"),
                "line 8: 2 satellites announced",
            ),
            (
                format!("{HEADER}> 2023 01 08 10 00  0.0000000  0  1\nR05  21000000.123\n"),
                "no observation types",
            ),
            (
                format!("{HEADER}> 2023 01 08 10 00  0.0000000  0  1\nG05  21000x00.123\n"),
                "line 9:",
            ),
            (format!("{HEADER}G05  21000000.123\n"), "epoch line"),
            (
                HEADER.replace("GPS         TIME", "GLO         TIME"),
                "time system GLO",
            ),
            (HEADER.replace("END OF HEADER", "COMMENT"), "no END OF HEADER"),
            (HEADER.replace("     3.04", "     2.11"), "version 3"),
        ];
        for (text, message) in cases {
            let e = parse(&text).unwrap_err().to_string();
            assert!(e.starts_with("rinex_obs: ") && e.contains(message), "{e}");
        }
    }
}
