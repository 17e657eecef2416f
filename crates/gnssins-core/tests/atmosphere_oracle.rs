//! Look angles and the broadcast ionosphere and standard troposphere against a
//! professional simulator's own values per satellite and epoch (Skydel,
//! ../shared/data/gnss-oracle/skydel-static: Klobuchar ionosphere, Saastamoinen
//! troposphere). Skipped where the shared data is absent.

use gnssins_core::earth::ecef_to_geodetic;
use gnssins_core::gnss::atmosphere::{klobuchar, look_angles, saastamoinen, scale_to, STANDARD_HUMIDITY};
use gnssins_core::gnss::rinex_nav;
use nalgebra::Vector3;
use std::path::Path;

mod common;
use common::{oracle, sat_files, RECEIVER};

/// Per epoch: GPS seconds of week, the satellite's ECEF position, the simulator's
/// elevation, ionospheric and tropospheric corrections (m).
fn rows(path: &Path) -> Vec<(f64, Vector3<f64>, f64, f64, f64)> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap_or_else(|| panic!("{name}"));
    let c = [
        col("GPS TOW"),
        col("ECEF X (m)"),
        col("ECEF Y (m)"),
        col("ECEF Z (m)"),
        col("Receiver Antenna Elevation (rad)"),
        col("Iono Correction (m)"),
        col("Tropo Correction (m)"),
    ];
    lines
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|v| v.parse().unwrap_or(f64::NAN)).collect();
            (
                f[c[0]],
                Vector3::new(f[c[1]], f[c[2]], f[c[3]]),
                f[c[4]],
                f[c[5]],
                f[c[6]],
            )
        })
        .collect()
}

#[test]
fn elevations_ionosphere_and_troposphere_match_the_simulator() {
    let Some(dir) = oracle() else {
        eprintln!("skipped: no oracle data");
        return;
    };
    let nav =
        rinex_nav::parse(&std::fs::read_to_string(dir.join("SkydelRINEX_S_20238959_7200S_GN.rnx")).unwrap()).unwrap();
    let (alpha, beta) = nav
        .klobuchar
        .expect("the GPS file's header has the Klobuchar coefficients");
    let rx = Vector3::from(RECEIVER);
    let (lat, lon, h) = ecef_to_geodetic(&rx);
    for (prefix, f) in [("L1CA_", 1_575.42e6), ("E1_", 1_575.42e6)] {
        let (mut worst_el, mut worst_iono, mut worst_tropo, mut n) = (0.0f64, 0.0f64, 0.0f64, 0);
        let mut sq_tropo = 0.0;
        for (_, file) in sat_files(&dir, prefix) {
            for (sow, sat, el_truth, iono, tropo) in rows(&file) {
                let (az, el) = look_angles(&rx, lat, lon, &sat);
                if el_truth < 0.0 {
                    continue;
                }
                let i = scale_to(klobuchar(&alpha, &beta, lat, lon, az, el, sow), f);
                let t = saastamoinen(lat, h, el, STANDARD_HUMIDITY);
                worst_el = worst_el.max((el - el_truth).abs());
                worst_iono = worst_iono.max((i - iono).abs());
                worst_tropo = worst_tropo.max((t - tropo).abs());
                sq_tropo += (t - tropo).powi(2);
                n += 1;
            }
        }
        let rms_tropo = (sq_tropo / n as f64).sqrt();
        println!(
            "{prefix}: {n} epochs, elevation {worst_el:.2e} rad, iono {worst_iono:.4} m, \
             tropo {worst_tropo:.4} m (rms {rms_tropo:.4} m)"
        );
        assert!(n > 350);
        // The geometry exactly; the broadcast ionosphere (1.7-6.3 m here) to 8 cm: the
        // simulator's pierce-point details differ slightly.
        assert!(worst_el < 1e-9 && worst_iono < 0.1, "{worst_el} {worst_iono}");
        // The troposphere (2.4 m at the zenith, 12 m at 10 deg): the simulator's
        // Saastamoinen has an atmosphere and a low-elevation mapping of its own (2.37 m
        // at the zenith, 13.1 m at 10 deg against 14.0 m by 1 / cos z); RTKLIB's form,
        // the one rnx2rtkp uses, is kept, and the difference bounded as measured.
        assert!(worst_tropo < 1.0 && rms_tropo < 0.25, "{worst_tropo} {rms_tropo}");
    }
}
