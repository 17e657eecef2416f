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
