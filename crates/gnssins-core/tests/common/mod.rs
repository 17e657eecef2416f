//! What the tests on the GNSS oracle share: where its files are, its receiver, its
//! per-satellite truth files.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// The oracle's folder (../shared/data/gnss-oracle/skydel-static), if present.
pub fn oracle() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/gnss-oracle/skydel-static");
    p.is_dir().then_some(p)
}

/// The receiver of the oracle run (its README), ECEF (m).
pub const RECEIVER: [f64; 3] = [-481_819.313_497_24, 5_507_219.953_754_01, 3_170_373.735_383_64];

/// The truth files of one signal (`L1CA_`, `E1_`, `B1_`) in satellite order, each with its
/// satellite number.
pub fn sat_files(dir: &Path, prefix: &str) -> Vec<(u8, PathBuf)> {
    let mut files: Vec<(u8, PathBuf)> = std::fs::read_dir(dir.join("sat_data"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter_map(|p| {
            let stem = p.file_stem()?.to_str()?.to_string();
            let prn = stem.strip_prefix(prefix)?.parse().ok()?;
            Some((prn, p))
        })
        .collect();
    files.sort();
    files
}
