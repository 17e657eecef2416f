//! Single-point positions of a real static receiver (an Emlid Reach M2's u-blox log
//! through convbin, ../shared/data/real/instinct-tckf, about 14 min) against RTKLIB's
//! `rnx2rtkp -p 0` with the same systems and atmosphere: the scatter of the epochs about
//! their mean (the receiver's position is not known).
//! Skipped where the shared data or RTKLIB is absent.

use gnssins_core::gnss::ephemeris::Constellation;
use gnssins_core::gnss::spp::{solve, SppSettings};
use gnssins_core::gnss::{rinex_nav, rinex_obs};
use nalgebra::Vector3;
use std::path::{Path, PathBuf};

mod common;

const OBS: &str = "reach-m2-01_raw_202306291111.23O";
const NAV: &str = "reach-m2-01_raw_202306291111.nav";

fn folder() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/instinct-tckf");
    p.join(OBS).is_file().then_some(p)
}

/// The single points of `systems` of every epoch that has one, with the broadcast
/// ionosphere.
fn single_points(obs: &rinex_obs::ObsFile, nav: &rinex_nav::NavFile, systems: &[Constellation]) -> Vec<Vector3<f64>> {
    let s = SppSettings {
        systems: systems.to_vec(),
        klobuchar: nav.klobuchar,
        ..SppSettings::default()
    };
    let mut out = Vec::new();
    let mut start = obs.approx_position;
    for e in &obs.epochs {
        if let Ok(sol) = solve(e, obs, nav, start, &s) {
            start = Some(sol.position);
            out.push(Vector3::from(sol.position));
        }
    }
    out
}

/// `rnx2rtkp -p 0` on `obs` and `nav` with the systems of the mask `navsys` (1 GPS, 4
/// GLONASS; RTKLIB's options file otherwise turns every system on), the broadcast
/// ionosphere and Saastamoinen, as this core: its scatter, its number of positions and
/// the distance between its mean and that of `ours`; None (said) without RTKLIB.
fn against_rtklib(obs: &Path, nav: &Path, ours: &[Vector3<f64>], navsys: u32) -> Option<(f64, usize, f64)> {
    let options = format!("pos1-ionoopt =brdc\npos1-tropopt =saas\npos1-navsys ={navsys}\n");
    let Some(positions) = common::rtklib_single(obs, &[nav.to_path_buf()], &[], Some(&options)) else {
        eprintln!("rnx2rtkp not installed: no comparison");
        return None;
    };
    let theirs: Vec<Vector3<f64>> = positions.into_iter().map(Vector3::from).collect();
    let (sr, nr) = scatter(&theirs);
    let mean = |p: &[Vector3<f64>]| p.iter().sum::<Vector3<f64>>() / p.len() as f64;
    Some((sr, nr, (mean(ours) - mean(&theirs)).norm()))
}

/// rms of the 3-D distances from the mean, and the number of positions.
fn scatter(p: &[Vector3<f64>]) -> (f64, usize) {
    let mean = p.iter().sum::<Vector3<f64>>() / p.len() as f64;
    let ss: f64 = p.iter().map(|x| (x - mean).norm_squared()).sum();
    ((ss / p.len() as f64).sqrt(), p.len())
}

#[test]
fn a_real_static_receiver_scatters_no_more_than_with_rtklib() {
    let Some(dir) = folder() else {
        eprintln!("skipped: no instinct-tckf data");
        return;
    };
    let obs = rinex_obs::parse(&std::fs::read_to_string(dir.join(OBS)).unwrap()).unwrap();
    let nav = rinex_nav::parse(&std::fs::read_to_string(dir.join(NAV)).unwrap()).unwrap();
    for (systems, name, navsys) in [
        (vec![Constellation::Gps], "GPS", 1),
        (vec![Constellation::Gps, Constellation::Glonass], "GPS+GLONASS", 5),
    ] {
        let ours = single_points(&obs, &nav, &systems);
        let (sc, n) = scatter(&ours);
        println!("gnssins {name}: {n} of {} epochs, scatter {sc:.3} m", obs.epochs.len());
        assert!(n as f64 > 0.95 * obs.epochs.len() as f64);
        let Some((sr, nr, mean_gap)) = against_rtklib(&dir.join(OBS), &dir.join(NAV), &ours, navsys) else {
            return;
        };
        println!("rnx2rtkp {name} brdc+saas: {nr} epochs, scatter {sr:.3} m; means {mean_gap:.3} m apart");
        assert_eq!(nr, n);
        assert!(sc <= sr, "{sc} {sr}");
    }
}

/// RINEX 2: GSI's station 0759 (RTKLIB's test data, ../shared/data/real/rtklib-test,
/// 2005-04-02, an hour at 30 s, GPS), its RINEX 2.10 observations turned into RINEX 3 by
/// convbin (as `[gnss_raw] coupling = "tight"` does) and its RINEX 2.10 navigation file
/// read by the core: the single points against `rnx2rtkp -p 0` on the RINEX 2 files
/// themselves. Skipped where the data or convbin is absent.
#[test]
fn rinex_2_observations_and_navigation_give_rtklib_s_single_points() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/rtklib-test");
    let (obs2, nav2) = (dir.join("07590920.05o"), dir.join("07590920.05n"));
    if !obs2.is_file() {
        eprintln!("skipped: no rtklib-test data");
        return;
    }
    let tmp = std::env::temp_dir().join(format!("gnssins-rinex2-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let obs3 = tmp.join("rover.obs");
    let converted = std::process::Command::new("convbin")
        .args(["-r", "rinex", "-v", "3.04", "-od", "-os", "-o"])
        .arg(&obs3)
        .arg(&obs2)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status();
    if !converted.is_ok_and(|s| s.success()) {
        std::fs::remove_dir_all(&tmp).unwrap();
        eprintln!("convbin not installed: skipped");
        return;
    }
    let obs = rinex_obs::parse(&std::fs::read_to_string(&obs3).unwrap()).unwrap();
    std::fs::remove_dir_all(&tmp).unwrap();
    let nav = rinex_nav::parse(&std::fs::read_to_string(&nav2).unwrap()).unwrap();
    assert!(nav.ephemerides.len() > 100 && nav.klobuchar.is_some());
    let ours = single_points(&obs, &nav, &[Constellation::Gps]);
    let (sc, n) = scatter(&ours);
    println!(
        "gnssins, RINEX 2: {n} of {} epochs, scatter {sc:.3} m",
        obs.epochs.len()
    );
    assert!(n as f64 > 0.95 * obs.epochs.len() as f64);
    let Some((sr, nr, mean_gap)) = against_rtklib(&obs2, &nav2, &ours, 1) else {
        return;
    };
    println!("rnx2rtkp, RINEX 2: {nr} epochs, scatter {sr:.3} m; means {mean_gap:.3} m apart");
    // The same epochs (five of five satellites on one side refused by GDOP, as RTKLIB
    // does); the scatter 1.674 m against RTKLIB's 1.602 m, the means 0.23 m apart.
    assert_eq!(nr, n);
    assert!(sc <= 1.05 * sr && mean_gap < 0.5, "{sc} {sr} {mean_gap}");
}
