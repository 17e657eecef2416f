//! The stored (uncompressed) members of a gnssins `.npz` IMU file read straight into the
//! columns of the (n, 7) record: one pass over each member's bytes that checks its zip
//! CRC-32, decodes the little-endian `f64` values into their columns and checks them
//! (finite; increasing times) while they are in cache. The Python reader finds the
//! members and their offsets (`gnssins.io.imu`); compressed members take its own path.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// Bytes read at once (a multiple of 8 x 3).
const CHUNK_BYTES: usize = 3 << 20;

/// One member: where its bytes start in the file, how many there are, their CRC-32, where
/// the array starts among them, and the record columns it fills (`width` from `column`).
#[derive(Debug, Clone, Copy)]
pub struct Member {
    /// Offset of the member's first byte in the file.
    pub start: u64,
    /// Bytes of the member (the .npy header and the array).
    pub size: u64,
    /// The zip directory's CRC-32 of those bytes.
    pub crc: u32,
    /// Offset of the array's first value among the member's bytes.
    pub array_offset: u64,
    /// First record column filled.
    pub column: usize,
    /// Values per row.
    pub width: usize,
    /// Whether this is the time column (checked to increase).
    pub time: bool,
}

/// What the read found.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Found {
    /// Index of a member whose bytes do not match their CRC-32.
    pub bad_crc: Option<usize>,
    /// First row with a non-finite value.
    pub non_finite: Option<usize>,
    /// First row whose time does not increase.
    pub not_increasing: Option<usize>,
}

/// Records of fewer rows are read on one thread.
const PARALLEL_MIN_ROWS: usize = 1 << 16;

/// Fills `out` (row-major, `columns` values per row) from the members of the file `path`:
/// the rows in two halves on two threads when the record is long (each half's page
/// faults, decoding and checks beside the other's), the CRC-32 of each member combined
/// from the halves'.
///
/// # Errors
/// The I/O error (a file shorter than a member says, for one), or a member whose array
/// does not hold `rows x width` values, as text.
pub fn fill_columns(path: &Path, out: &mut [f64], columns: usize, members: &[Member]) -> Result<Found, String> {
    let rows = out.len() / columns.max(1);
    for (m_index, m) in members.iter().enumerate() {
        let data = m
            .size
            .checked_sub(m.array_offset)
            .ok_or("array offset past the member")?;
        if data != (rows * m.width * 8) as u64 || m.column + m.width > columns {
            return Err(format!(
                "member {m_index}: {data} bytes of values for {rows} rows of {}",
                m.width
            ));
        }
    }
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(2);
    let mid = if threads > 1 && rows >= PARALLEL_MIN_ROWS {
        rows / 2
    } else {
        rows
    };
    let (lower, upper) = out.split_at_mut(mid * columns);
    let (a, b) = std::thread::scope(|scope| {
        let other = (mid < rows).then(|| scope.spawn(|| fill_rows(path, upper, columns, members, mid)));
        let a = fill_rows(path, lower, columns, members, 0);
        let b = other.map(|h| h.join().unwrap_or_else(|_| Err("a reader thread panicked".into())));
        (a, b)
    });
    let mut a = a?;
    let mut found = Found {
        bad_crc: None,
        non_finite: a.non_finite,
        not_increasing: a.not_increasing,
    };
    if let Some(b) = b {
        let b = b?;
        for (h, hb) in a.crcs.iter_mut().zip(&b.crcs) {
            h.combine(hb);
        }
        found.non_finite = found.non_finite.or(b.non_finite);
        // The halves meet: the first time of the upper one after the last of the lower.
        if let Some(m) = members.iter().find(|m| m.time) {
            let (last, first) = (out[(mid - 1) * columns + m.column], out[mid * columns + m.column]);
            if found.not_increasing.is_none() && first.partial_cmp(&last) != Some(std::cmp::Ordering::Greater) {
                found.not_increasing = Some(mid);
            }
        }
        found.not_increasing = found.not_increasing.or(b.not_increasing);
    }
    found.bad_crc = a.crcs.into_iter().zip(members).position(|(h, m)| h.finalize() != m.crc);
    Ok(found)
}

/// What the read of some rows found: the CRC-32 state of each member's bytes read (the
/// .npy header with the first rows), the first row (of the record) with a non-finite value
/// and the first whose time does not increase within these rows.
struct RowsFound {
    crcs: Vec<crc32fast::Hasher>,
    non_finite: Option<usize>,
    not_increasing: Option<usize>,
}

/// Fills `out`, the rows from `first` on, from every member (each member's header too
/// when `first` is 0).
fn fill_rows(
    path: &Path,
    out: &mut [f64],
    columns: usize,
    members: &[Member],
    first: usize,
) -> Result<RowsFound, String> {
    let rows = out.len() / columns.max(1);
    let mut found = RowsFound {
        crcs: Vec::with_capacity(members.len()),
        non_finite: None,
        not_increasing: None,
    };
    let mut file = File::open(path).map_err(|e| e.to_string())?;
    let mut buf = vec![0u8; CHUNK_BYTES];
    for m in members {
        let row_bytes = m.width * 8;
        let mut crc = crc32fast::Hasher::new();
        if first == 0 {
            file.seek(SeekFrom::Start(m.start)).map_err(|e| e.to_string())?;
            let mut header = vec![0u8; m.array_offset as usize];
            file.read_exact(&mut header).map_err(|e| e.to_string())?;
            crc.update(&header);
        } else {
            let at = m.start + m.array_offset + (first * row_bytes) as u64;
            file.seek(SeekFrom::Start(at)).map_err(|e| e.to_string())?;
        }
        let per_chunk = (CHUNK_BYTES / row_bytes).max(1);
        let mut row = 0;
        let mut last = f64::NEG_INFINITY;
        while row < rows {
            let take = per_chunk.min(rows - row);
            let bytes = &mut buf[..take * row_bytes];
            file.read_exact(bytes).map_err(|e| e.to_string())?;
            crc.update(bytes);
            for (r, chunk) in bytes.chunks_exact(row_bytes).enumerate() {
                let k = row + r;
                let dest = &mut out[k * columns + m.column..k * columns + m.column + m.width];
                for (d, b) in dest.iter_mut().zip(chunk.chunks_exact(8)) {
                    *d = f64::from_le_bytes(b.try_into().expect("8 bytes"));
                }
                if found.non_finite.is_none_or(|f| first + k < f) && dest.iter().any(|v| !v.is_finite()) {
                    found.non_finite = Some(first + k);
                }
                if m.time {
                    let increases = dest[0].partial_cmp(&last) == Some(std::cmp::Ordering::Greater);
                    if found.not_increasing.is_none() && !increases {
                        found.not_increasing = Some(first + k);
                    }
                    last = dest[0];
                }
            }
            row += take;
        }
        found.crcs.push(crc);
    }
    Ok(found)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn members_fill_their_columns_and_are_checked() {
        let dir = std::env::temp_dir().join(format!("gnssins-npz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("m.bin");
        let rows = 3 * (CHUNK_BYTES / 24) + 5;
        // Two members: a time column (8-byte header) and a 2-wide block (no header).
        let mut bytes = b"HEADER!!".to_vec();
        let times: Vec<f64> = (0..rows).map(|k| k as f64 * 0.01).collect();
        bytes.extend(times.iter().flat_map(|t| t.to_le_bytes()));
        let second = bytes.len() as u64;
        let pairs: Vec<f64> = (0..2 * rows).map(|k| -(k as f64)).collect();
        bytes.extend(pairs.iter().flat_map(|v| v.to_le_bytes()));
        std::fs::write(&path, &bytes).unwrap();
        let crc = |b: &[u8]| {
            let mut h = crc32fast::Hasher::new();
            h.update(b);
            h.finalize()
        };
        let members = [
            Member {
                start: 0,
                size: second,
                crc: crc(&bytes[..second as usize]),
                array_offset: 8,
                column: 0,
                width: 1,
                time: true,
            },
            Member {
                start: second,
                size: bytes.len() as u64 - second,
                crc: crc(&bytes[second as usize..]),
                array_offset: 0,
                column: 1,
                width: 2,
                time: false,
            },
        ];
        let mut out = vec![f64::NAN; rows * 3];
        assert_eq!(fill_columns(&path, &mut out, 3, &members).unwrap(), Found::default());
        for k in [0, 1, rows / 2, rows - 1] {
            assert_eq!(out[3 * k..3 * k + 3], [times[k], pairs[2 * k], pairs[2 * k + 1]]);
        }
        // A wrong CRC, a NaN, a time that steps back.
        let mut wrong = members;
        wrong[1].crc ^= 1;
        bytes[8 + 8 * 7..8 + 8 * 8].copy_from_slice(&0.0f64.to_le_bytes());
        let nan_at = second as usize + 16 * (rows - 2);
        bytes[nan_at..nan_at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        let f = fill_columns(&path, &mut out, 3, &wrong).unwrap();
        assert_eq!(f.bad_crc, Some(0));
        assert_eq!(f.not_increasing, Some(7));
        assert_eq!(f.non_finite, Some(rows - 2));
        // A member that does not hold the rows.
        assert!(fill_columns(&path, &mut out[..30], 3, &members).is_err());
        // Where the two halves meet: a time that does not increase exactly there, the
        // other faults repaired (the CRCs of the changed bytes taken anew).
        let mid = rows / 2;
        bytes[8 + 8 * 7..8 + 8 * 8].copy_from_slice(&(0.07f64).to_le_bytes());
        bytes[nan_at..nan_at + 8].copy_from_slice(&pairs[2 * (rows - 2)].to_le_bytes());
        let at = 8 + 8 * mid;
        bytes[at..at + 8].copy_from_slice(&times[mid - 1].to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        let mut fixed = members;
        fixed[0].crc = crc(&bytes[..second as usize]);
        let f = fill_columns(&path, &mut out, 3, &fixed).unwrap();
        assert_eq!(
            f,
            Found {
                not_increasing: Some(mid),
                ..Found::default()
            }
        );
        // A short record, read on one thread, finds the same faults.
        let short = 1000;
        let mut small = b"HEADER!!".to_vec();
        small.extend(times[..short].iter().flat_map(|t| t.to_le_bytes()));
        small[8 + 8 * 500..8 + 8 * 501].copy_from_slice(&f64::INFINITY.to_le_bytes());
        std::fs::write(&path, &small).unwrap();
        let one = [Member {
            size: small.len() as u64,
            crc: crc(&small) ^ 1,
            ..members[0]
        }];
        let mut out = vec![0.0; short];
        let f = fill_columns(&path, &mut out, 1, &one).unwrap();
        assert_eq!(
            (f.bad_crc, f.non_finite, f.not_increasing),
            (Some(0), Some(500), Some(501))
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
