//! Full-rate binary products written while the filter runs: the SBET trajectory and its
//! smrmsg error file (record layouts in `gnssins_core::sbet`). The smoothed solution
//! arrives from the reverse pass in decreasing time; records are buffered in chunks and
//! each chunk written at its place in the pre-sized file, so the file is in time order
//! and the solution is never held in memory at the full rate. A writer thread per file
//! does the writing (the kernel's page-cache work, about 2.8 s per GB on the development
//! machine), so it overlaps the filter on another core; at most [`IN_FLIGHT`] chunks wait.

use gnssins_core::filter::{SolutionSample, SolutionSink};
use gnssins_core::sbet::{sbet_record, smrmsg_epochs, smrmsg_record, SBET_FIELDS, SMRMSG_FIELDS};
use gnssins_core::CoreError;
use std::fs::File;
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, SyncSender};
use std::thread::JoinHandle;

/// Records per chunk written at once.
const CHUNK: usize = 8192;
/// Chunks handed to the writer thread and not yet written, at most.
const IN_FLIGHT: usize = 8;

/// A chunk of little-endian record bytes and its byte offset in the file.
type Chunk = (u64, Vec<u8>);

/// The thread that writes a file's chunks at their offsets, in the order sent.
struct Writer {
    tx: Option<SyncSender<Chunk>>,
    handle: Option<JoinHandle<std::io::Result<()>>>,
}

impl Writer {
    fn spawn(mut file: File) -> Self {
        let (tx, rx) = sync_channel::<Chunk>(IN_FLIGHT);
        let handle = std::thread::spawn(move || {
            for (offset, bytes) in rx {
                file.seek(SeekFrom::Start(offset))?;
                file.write_all(&bytes)?;
            }
            file.flush()
        });
        Self {
            tx: Some(tx),
            handle: Some(handle),
        }
    }

    /// Hands a chunk over; false when the thread has stopped (its error comes with
    /// [`Writer::join`]).
    fn send(&self, chunk: Chunk) -> bool {
        self.tx.as_ref().is_some_and(|tx| tx.send(chunk).is_ok())
    }

    /// Waits until everything sent is written; the first I/O error, if any.
    fn join(&mut self) -> std::io::Result<()> {
        self.tx = None;
        match self.handle.take() {
            Some(h) => h
                .join()
                .unwrap_or_else(|_| Err(std::io::Error::other("the writer thread panicked"))),
            None => Ok(()),
        }
    }
}

/// A file of `n` fixed-size records filled in increasing or decreasing record order.
struct RecordFile<const W: usize> {
    writer: Writer,
    path: PathBuf,
    n: usize,
    descending: bool,
    /// Position of `buf[0]`.
    first: usize,
    buf: Vec<[f64; W]>,
    written: usize,
}

impl<const W: usize> RecordFile<W> {
    fn create(path: &Path, n: usize, descending: bool) -> Result<Self, CoreError> {
        let file = File::create(path).map_err(|e| io_error(path, &e))?;
        Ok(Self {
            writer: Writer::spawn(file),
            path: path.to_path_buf(),
            n,
            descending,
            first: if descending { n.wrapping_sub(1) } else { 0 },
            buf: Vec::with_capacity(CHUNK),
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
        let bytes: Vec<u8> = if cfg!(target_endian = "little") {
            bytemuck::cast_slice(self.buf.as_flattened()).to_vec()
        } else {
            self.buf.iter().flatten().flat_map(|v| v.to_le_bytes()).collect()
        };
        let offset = (start * W * 8) as u64;
        if !self.writer.send((offset, bytes)) {
            let e = self.writer.join().err();
            let e = e.unwrap_or_else(|| std::io::Error::other("the writer thread stopped"));
            return Err(io_error(&self.path, &e));
        }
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
        self.writer.join().map_err(|e| io_error(&self.path, &e))?;
        if self.written != self.n {
            return Err(CoreError::Output(format!(
                "{}: {} of {} records written",
                self.path.display(),
                self.written,
                self.n
            )));
        }
        Ok(())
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
