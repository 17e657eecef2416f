//! Single-point positions of the professional simulator's static receiver (Skydel,
//! ../shared/data/gnss-oracle/skydel-static, 49 epochs) from its own observation and
//! navigation files, against its known position, and against RTKLIB's `rnx2rtkp -p 0` on
//! the same files where RTKLIB is installed. Skipped where the shared data is absent.

use gnssins_core::gnss::ephemeris::Constellation;
use gnssins_core::gnss::rinex_nav;
use gnssins_core::gnss::rinex_obs;
use gnssins_core::gnss::spp::{solve, SppSettings};
use nalgebra::Vector3;
use std::path::Path;

mod common;
use common::{oracle, rtklib_single, RECEIVER};
const OBS: &str = "SkydelRINEX_S_20230080959_04H_02Z_MO.rnx";
const NAV: [&str; 4] = [
    "SkydelRINEX_S_20238959_7200S_GN.rnx",
    "SkydelRINEX_S_20238959_600S_EN.rnx",
    "SkydelRINEX_S_20238959_1800S_RN.rnx",
    "SkydelRINEX_S_20238959_3600S_CN.rnx",
];

/// The 3-D error (m) of each epoch's position.
fn ours(dir: &Path, systems: &[Constellation]) -> Vec<f64> {
    let obs = rinex_obs::parse(&std::fs::read_to_string(dir.join(OBS)).unwrap()).unwrap();
    let mut nav = rinex_nav::NavFile::default();
    for n in NAV {
        nav.merge(rinex_nav::parse(&std::fs::read_to_string(dir.join(n)).unwrap()).unwrap());
    }
    let s = SppSettings {
        systems: systems.to_vec(),
        klobuchar: nav.klobuchar,
        ..SppSettings::default()
    };
    let truth = Vector3::from(RECEIVER);
    obs.epochs
        .iter()
        .map(|e| {
            let sol = solve(e, &obs, &nav, None, &s).unwrap();
            (Vector3::from(sol.position) - truth).norm()
        })
        .collect()
}

/// RTKLIB's single-point errors on the same files, with its defaults of `-p 0` or
/// (`atmosphere`) with the broadcast ionosphere and Saastamoinen troposphere this core
/// uses; None without RTKLIB. (RTKLIB 2.4.3 reads no observation at all when the BeiDou
/// navigation file is among its inputs: it gets GPS, Galileo and GLONASS's.)
fn rtklib(dir: &Path, systems: &str, atmosphere: bool) -> Option<Vec<f64>> {
    // The systems by the options file's mask alone: with `-sys` beside it, any letters
    // gave the same 13 satellites an epoch (GPS and GLONASS).
    let navsys: u32 = [('G', 1), ('R', 4), ('E', 8)]
        .iter()
        .filter(|(c, _)| systems.contains(*c))
        .map(|(_, bit)| bit)
        .sum();
    let mut options = format!("pos1-navsys ={navsys}\n");
    if atmosphere {
        options.push_str("pos1-ionoopt =brdc\npos1-tropopt =saas\n");
    }
    let nav: Vec<_> = NAV[..3].iter().map(|n| dir.join(n)).collect();
    let positions = rtklib_single(&dir.join(OBS), &nav, &[], Some(options.as_str()))?;
    let truth = Vector3::from(RECEIVER);
    Some(
        positions
            .into_iter()
            .map(|p| (Vector3::from(p) - truth).norm())
            .collect(),
    )
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

#[test]
fn single_epoch_positions_of_the_static_receiver() {
    let Some(dir) = oracle() else {
        eprintln!("skipped: no oracle data");
        return;
    };
    for (systems, letters) in [
        (vec![Constellation::Gps], "G"),
        (vec![Constellation::Gps, Constellation::Galileo], "G,E"),
        (vec![Constellation::Gps, Constellation::Glonass], "G,R"),
        (
            vec![Constellation::Gps, Constellation::Galileo, Constellation::Glonass],
            "G,E,R",
        ),
    ] {
        let e = ours(&dir, &systems);
        assert_eq!(e.len(), 49);
        let max = e.iter().copied().fold(0.0, f64::max);
        println!("gnssins {letters}: rms {:.3} m, max {max:.3} m", rms(&e));
        assert!(rms(&e) < 2.0 && max < 4.0);
        for atmosphere in [false, true] {
            match rtklib(&dir, letters, atmosphere) {
                Some(r) => {
                    let r_max = r.iter().copied().fold(0.0, f64::max);
                    println!(
                        "rnx2rtkp -p 0 {letters}{}: {} epochs, rms {:.3} m, max {r_max:.3} m",
                        if atmosphere { " brdc+saas" } else { "" },
                        r.len(),
                        rms(&r)
                    );
                    assert_eq!(r.len(), 49);
                    assert!(rms(&e) <= rms(&r), "{} {}", rms(&e), rms(&r));
                }
                None => eprintln!("rnx2rtkp not installed: no comparison"),
            }
        }
    }
}
