//! Full-rate binary products written while the filter runs: the SBET trajectory and its
//! smrmsg error file (record layouts in `gnssins_core::sbet`). The smoothed solution
//! arrives from the reverse pass in decreasing time; records are buffered in chunks and
//! each chunk written at its place in the pre-sized file, so the file is in time order
//! and the solution is never held in memory at the full rate.

use gnssins_core::filter::{SolutionSample, SolutionSink};
use gnssins_core::sbet::{sbet_record, smrmsg_epochs, smrmsg_record, SBET_FIELDS, SMRMSG_FIELDS};
use gnssins_core::CoreError;
use std::fs::File;
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Records per chunk written at once.
const CHUNK: usize = 8192;

/// A file of `n` fixed-size records filled in increasing or decreasing record order.
struct RecordFile<const W: usize> {
    file: File,
    path: PathBuf,
    n: usize,
    descending: bool,
    /// Position of `buf[0]`.
    first: usize,
    buf: Vec<[f64; W]>,
    /// Little-endian bytes of `buf` on a big-endian machine.
    bytes: Vec<u8>,
    written: usize,
}

impl<const W: usize> RecordFile<W> {
    fn create(path: &Path, n: usize, descending: bool) -> Result<Self, CoreError> {
        let file = File::create(path).map_err(|e| io_error(path, &e))?;
        Ok(Self {
            file,
            path: path.to_path_buf(),
            n,
            descending,
            first: if descending { n.wrapping_sub(1) } else { 0 },
            buf: Vec::with_capacity(CHUNK),
            bytes: Vec::new(),
            written: 0,
        })
    }

    /// Appends the record at `position`, which must follow the previous one.
    fn push(&mut self, position: usize, rec: [f64; W]) -> Result<(), CoreError> {
        let expected = if self.descending {
            self.first.wrapping_sub(self.buf.len())
        } else {
            self.first + self.buf.len()
        };
        if position != expected || position >= self.n {
            return Err(CoreError::Output(format!(
                "{}: record {position} out of order (expected {expected})",
                self.path.display()
            )));
        }
        self.buf.push(rec);
        if self.buf.len() == CHUNK {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), CoreError> {
        let len = self.buf.len();
        if len == 0 {
            return Ok(());
        }
        let start = if self.descending {
            self.first + 1 - len
        } else {
            self.first
        };
        if self.descending {
            self.buf.reverse();
        }
        let bytes: &[u8] = if cfg!(target_endian = "little") {
            bytemuck::cast_slice(self.buf.as_flattened())
        } else {
            self.bytes.clear();
            for v in self.buf.iter().flatten() {
                self.bytes.extend_from_slice(&v.to_le_bytes());
            }
            &self.bytes
        };
        let offset = (start * W * 8) as u64;
        self.file
            .seek(SeekFrom::Start(offset))
            .and_then(|_| self.file.write_all(bytes))
            .map_err(|e| io_error(&self.path, &e))?;
        self.written += len;
        self.first = if self.descending {
            self.first.wrapping_sub(len)
        } else {
            self.first + len
        };
        self.buf.clear();
        Ok(())
    }

    fn finish(&mut self) -> Result<(), CoreError> {
        self.flush()?;
        if self.written != self.n {
            return Err(CoreError::Output(format!(
                "{}: {} of {} records written",
                self.path.display(),
                self.written,
                self.n
            )));
        }
        self.file.flush().map_err(|e| io_error(&self.path, &e))
    }
}

fn io_error(path: &Path, e: &std::io::Error) -> CoreError {
    CoreError::Output(format!("{}: {e}", path.display()))
}

/// The SBET (every IMU epoch) and smrmsg (every `interval` s) files of one solution.
pub struct BinaryProducts {
    sbet: Option<RecordFile<SBET_FIELDS>>,
    smrmsg: Option<RecordFile<SMRMSG_FIELDS>>,
    /// IMU epochs with an smrmsg record, increasing.
    smrmsg_at: Vec<usize>,
    /// Next entry of `smrmsg_at` expected.
    cursor: usize,
    descending: bool,
}

impl BinaryProducts {
    /// Creates the files for a record of `n` epochs at `times`; the solution will arrive
    /// in decreasing order when `descending` (smoothed) and increasing otherwise.
    pub fn create(
        sbet: Option<&Path>,
        smrmsg: Option<&Path>,
        interval_s: f64,
        n: usize,
        times: impl Iterator<Item = f64>,
        descending: bool,
    ) -> Result<Self, CoreError> {
        let smrmsg_at = smrmsg_epochs(times, interval_s);
        let mut out = Self {
            sbet: None,
            smrmsg: None,
            cursor: if descending { smrmsg_at.len().wrapping_sub(1) } else { 0 },
            smrmsg_at,
            descending,
        };
        if let Some(p) = sbet {
            out.sbet = Some(RecordFile::create(p, n, descending)?);
        }
        if let Some(p) = smrmsg {
            out.smrmsg = Some(RecordFile::create(p, out.smrmsg_at.len(), descending)?);
        }
        Ok(out)
    }

    /// Writes what is buffered and checks that every record was written.
    pub fn finish(&mut self) -> Result<(), CoreError> {
        if let Some(f) = &mut self.sbet {
            f.finish()?;
        }
        if let Some(f) = &mut self.smrmsg {
            f.finish()?;
        }
        Ok(())
    }

    /// Removes the files (after a failed run).
    pub fn remove(self) {
        for p in [self.sbet.map(|f| f.path), self.smrmsg.map(|f| f.path)]
            .into_iter()
            .flatten()
        {
            let _ = std::fs::remove_file(p);
        }
    }
}

impl SolutionSink for BinaryProducts {
    fn sample(&mut self, s: &SolutionSample<'_>) -> Result<(), CoreError> {
        if let Some(f) = &mut self.sbet {
            f.push(s.index, sbet_record(s))?;
        }
        if self.smrmsg_at.get(self.cursor) == Some(&s.index) {
            if let Some(f) = &mut self.smrmsg {
                f.push(self.cursor, smrmsg_record(s))?;
            }
            self.cursor = if self.descending {
                self.cursor.wrapping_sub(1)
            } else {
                self.cursor + 1
            };
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(path: &Path) -> Vec<f64> {
        std::fs::read(path)
            .unwrap()
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
            .collect()
    }

    #[test]
    fn records_land_in_order_whichever_way_they_arrive() {
        let dir = std::env::temp_dir().join(format!("gnssins-products-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let n = 3 * CHUNK + 17;
        for descending in [false, true] {
            let path = dir.join(format!("r{descending}.bin"));
            let mut f = RecordFile::<2>::create(&path, n, descending).unwrap();
            let order: Vec<usize> = if descending {
                (0..n).rev().collect()
            } else {
                (0..n).collect()
            };
            for k in order {
                f.push(k, [k as f64, -(k as f64)]).unwrap();
            }
            f.finish().unwrap();
            let v = read(&path);
            assert_eq!(v.len(), 2 * n);
            assert!(v.chunks_exact(2).enumerate().all(|(k, r)| r == [k as f64, -(k as f64)]));
        }
        let mut f = RecordFile::<1>::create(&dir.join("bad.bin"), 4, false).unwrap();
        f.push(0, [0.0]).unwrap();
        assert!(f.push(2, [0.0]).is_err());
        assert!(f.finish().is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
