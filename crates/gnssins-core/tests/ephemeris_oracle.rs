//! Satellite positions and clocks from the broadcast ephemerides of a professional
//! simulator's run (Skydel, ../shared/data/gnss-oracle/skydel-static) against that
//! simulator's own truth per satellite and epoch. Skipped where the shared data is absent.

use gnssins_core::gnss::ephemeris::{beidou_geo, max_age_s, select, Constellation, SystemTime, C_LIGHT};
use gnssins_core::gnss::rinex_nav;

mod common;
use common::{oracle, sat_files};

struct Truth {
    tow: f64,
    week: i32,
    range: f64,
    position: [f64; 3],
    clock: f64,
}

fn truth(path: &std::path::Path) -> Vec<Truth> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap_or_else(|| panic!("{name}"));
    let (x, y, z, r, c, tow, wk) = (
        col("ECEF X (m)"),
        col("ECEF Y (m)"),
        col("ECEF Z (m)"),
        col("Range (m)"),
        col("Clock Correction (s)"),
        col("GPS TOW"),
        col("GPS Week Number"),
    );
    lines
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|v| v.parse().unwrap_or(f64::NAN)).collect();
            Truth {
                tow: f[tow],
                week: f[wk] as i32,
                range: f[r],
                position: [f[x], f[y], f[z]],
                clock: f[c],
            }
        })
        .collect()
}

/// The largest position and clock differences of every satellite of a system against the
/// simulator's truth, at the transmission time of each epoch.
fn compare(dir: &std::path::Path, nav: &str, prefix: &str, sys: Constellation) -> (f64, f64, usize) {
    let text = std::fs::read_to_string(dir.join(nav)).unwrap();
    let file = rinex_nav::parse(&text).unwrap();
    let (mut worst_pos, mut worst_clk, mut n) = (0.0f64, 0.0f64, 0);
    for (prn, f) in sat_files(dir, prefix) {
        if sys == Constellation::BeiDou && beidou_geo(prn) {
            // The oracle's geostationary truth is not that of its own broadcast records
            // (C01: clock 4.7e-9 s in the truth, af0 9.2e-4 s in the record; positions
            // 1.7-4.4 km apart): its GEO orbits are the simulator's own.
            continue;
        }
        let mut sat_pos = 0.0f64;
        let mut sat_clk = 0.0f64;
        for t in truth(&f) {
            let gps = SystemTime {
                week: t.week,
                sow: t.tow - t.range / C_LIGHT,
            };
            let st = SystemTime::from_gps(&gps, sys);
            let Some(e) = select(&file.ephemerides, sys, prn, &st, max_age_s(sys)) else {
                continue;
            };
            let s = e.state(&st);
            let d = (0..3)
                .map(|i| (s.position[i] - t.position[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            let clk = (s.clock_s - e.first_signal_group_delay() - t.clock).abs();
            sat_pos = sat_pos.max(d);
            sat_clk = sat_clk.max(clk);
            n += 1;
        }
        println!(
            "{prefix}{prn:02}: position {sat_pos:.4} m, clock {:.3} ns",
            sat_clk * 1e9
        );
        worst_pos = worst_pos.max(sat_pos);
        worst_clk = worst_clk.max(sat_clk);
    }
    (worst_pos, worst_clk, n)
}

#[test]
fn keplerian_satellites_are_the_simulators_own() {
    let Some(dir) = oracle() else {
        eprintln!("shared gnss-oracle data not present: skipped");
        return;
    };
    for (nav, prefix, sys) in [
        ("SkydelRINEX_S_20238959_7200S_GN.rnx", "L1CA_", Constellation::Gps),
        ("SkydelRINEX_S_20238959_600S_EN.rnx", "E1_", Constellation::Galileo),
        ("SkydelRINEX_S_20238959_3600S_CN.rnx", "B1_", Constellation::BeiDou),
    ] {
        let (pos, clk, n) = compare(&dir, nav, prefix, sys);
        println!(
            "{sys:?}: {n} epochs, largest position difference {pos:.5} m, clock {:.4} ns",
            clk * 1e9
        );
        assert!(n > 300, "{sys:?}: {n}");
        // Measured: 0.2 mm and 1e-3 ns (GPS), 0.04 mm (Galileo), 0.1 mm (BeiDou MEO/IGSO).
        assert!(pos < 1e-3 && clk < 1e-10, "{sys:?}: {pos} m, {clk} s");
    }
}

/// A satellite as RTKLIB's trace gives it: slot, transmission time (s of week), position
/// (m), clock (s).
type Traced = (u8, f64, [f64; 3], f64);

/// RTKLIB's GLONASS satellites at the oracle's epochs: `rnx2rtkp -p 0 -x 4` traces each
/// satellite's position (mm) and clock (ps) at its transmission time (us) in `satposs`;
/// per (slot, transmission time in s of week): position, clock (s). None without RTKLIB.
fn rtklib_glonass(dir: &std::path::Path, nav: &str) -> Option<Vec<Traced>> {
    let tmp = std::env::temp_dir().join(format!("gnssins-glonass-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let conf = tmp.join("o.conf");
    std::fs::write(&conf, "pos1-navsys =4\npos1-elmask =0\n").unwrap();
    let out = tmp.join("out.pos");
    let status = std::process::Command::new("rnx2rtkp")
        .args(["-p", "0", "-x", "4", "-k"])
        .arg(&conf)
        .arg("-o")
        .arg(&out)
        .arg(dir.join("SkydelRINEX_S_20230080959_04H_02Z_MO.rnx"))
        .arg(dir.join(nav))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status();
    let trace = status
        .ok()
        .filter(|s| s.success())
        .and_then(|_| std::fs::read_to_string(tmp.join("out.pos.trace")).ok());
    std::fs::remove_dir_all(&tmp).unwrap();
    let mut rows = Vec::new();
    for l in trace?.lines().filter(|l| l.contains(" rs=") && l.contains(" dts=")) {
        // "4 2023/01/08 09:59:59.922455 sat=34 rs= x y z dts= ns var= ..." (a negative
        // value follows its "=" without a blank); the record is within its first day,
        // 2023-01-08, GPS week 2244's Sunday; RTKLIB numbers GLONASS from 33 (R01).
        let f: Vec<&str> = l.split_whitespace().collect();
        assert_eq!(f[1], "2023/01/08", "{l}");
        let hms: Vec<f64> = f[2].split(':').map(|v| v.parse().unwrap()).collect();
        let after = |key: &str| l.split_once(key).map(|(_, r)| r).unwrap();
        let sat: u8 = after("sat=").split_whitespace().next().unwrap().parse().unwrap();
        let rs: Vec<f64> = after("rs=")
            .split("dts=")
            .next()
            .unwrap()
            .split_whitespace()
            .map(|v| v.parse().unwrap())
            .collect();
        let dts: f64 = after("dts=").split_whitespace().next().unwrap().parse().unwrap();
        let tow = hms[0] * 3600.0 + hms[1] * 60.0 + hms[2];
        rows.push((sat - 32, tow, [rs[0], rs[1], rs[2]], dts * 1e-9));
    }
    Some(rows)
}

/// GLONASS: the broadcast state vectors integrated to each epoch's transmission time
/// against the simulator's truth, and RTKLIB's of the same navigation file. The
/// simulator's truth is not the broadcast model's (unlike the Keplerian systems'): the
/// state vectors of 2^-11 km and clocks of 2^-30 s resolution, fitted at 30 min
/// intervals, are metres and nanoseconds from it; both programs integrate the same
/// equations and agree to millimetres.
#[test]
fn glonass_satellites_are_the_simulators_own() {
    use gnssins_core::gnss::glonass;
    let Some(dir) = oracle() else {
        eprintln!("shared gnss-oracle data not present: skipped");
        return;
    };
    let text = std::fs::read_to_string(dir.join("SkydelRINEX_S_20238959_1800S_RN.rnx")).unwrap();
    let file = rinex_nav::parse(&text).unwrap();
    assert!(file.glonass.len() > 50, "{} records", file.glonass.len());
    let (mut worst_pos, mut worst_clk, mut n) = (0.0f64, 0.0f64, 0);
    for (slot, f) in sat_files(&dir, "G1_") {
        let (mut sat_pos, mut sat_clk) = (0.0f64, 0.0f64);
        for t in truth(&f) {
            let tx = SystemTime {
                week: t.week,
                sow: t.tow - t.range / C_LIGHT,
            };
            let Some(e) = glonass::select(&file.glonass, slot, &tx) else {
                continue;
            };
            let s = e.state(&tx);
            let d = (0..3)
                .map(|i| (s.position[i] - t.position[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            sat_pos = sat_pos.max(d);
            sat_clk = sat_clk.max((s.clock_s - t.clock).abs());
            n += 1;
        }
        println!("R{slot:02}: position {sat_pos:.4} m, clock {:.3} ns", sat_clk * 1e9);
        worst_pos = worst_pos.max(sat_pos);
        worst_clk = worst_clk.max(sat_clk);
    }
    println!(
        "GLONASS: {n} epochs, largest position difference {worst_pos:.4} m, clock {:.4} ns",
        worst_clk * 1e9
    );
    assert!(n > 250, "{n}");
    // Measured: 2.44 m (R17) and 3.19 ns (R11, R17); RTKLIB the same to 2 mm.
    assert!(worst_pos < 3.0 && worst_clk < 4e-9, "{worst_pos} m, {worst_clk} s");
    let Some(theirs) = rtklib_glonass(&dir, "SkydelRINEX_S_20238959_1800S_RN.rnx") else {
        eprintln!("rnx2rtkp not installed: no comparison");
        return;
    };
    let (mut apart, mut clk_apart, mut worst_theirs, mut m) = (0.0f64, 0.0f64, 0.0f64, 0);
    for (slot, f) in sat_files(&dir, "G1_") {
        for t in truth(&f) {
            let tx = t.tow - t.range / C_LIGHT;
            let Some((_, rt, rs, rc)) = theirs.iter().find(|r| r.0 == slot && (r.1 - tx).abs() < 1e-4) else {
                continue;
            };
            let at = SystemTime { week: t.week, sow: *rt };
            let Some(e) = glonass::select(&file.glonass, slot, &at) else {
                continue;
            };
            let s = e.state(&at);
            let gap = (0..3).map(|i| (s.position[i] - rs[i]).powi(2)).sum::<f64>().sqrt();
            let theirs_off = (0..3).map(|i| (rs[i] - t.position[i]).powi(2)).sum::<f64>().sqrt();
            apart = apart.max(gap);
            clk_apart = clk_apart.max((s.clock_s - rc).abs());
            worst_theirs = worst_theirs.max(theirs_off);
            m += 1;
        }
    }
    println!(
        "RTKLIB: {m} epochs, largest position difference to the truth {worst_theirs:.4} m; \
         gnssins and RTKLIB at most {apart:.4} m and {:.4} ns apart",
        clk_apart * 1e9
    );
    assert!(m > 200, "{m}");
    assert!(
        worst_pos <= worst_theirs + 1e-2,
        "{worst_pos} m, RTKLIB {worst_theirs} m"
    );
    assert!(apart < 1e-2 && clk_apart < 1e-11, "{apart} m, {clk_apart} s");
}
