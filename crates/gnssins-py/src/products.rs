//! Full-rate binary products written while the filter runs: the SBET trajectory and its
//! smrmsg error file (record layouts in `gnssins_core::sbet`). The core hands the solution
//! over in two parts ([`SplitSolution`]): with concurrent passes the reverse pass
//! delivers the epochs below the meeting in decreasing time while the forward pass
//! delivers those above in increasing time. Records are buffered in chunks and each chunk
//! written at its place in the file, so the file is in time order and the solution is
//! never held in memory at the full rate. Each laser scanner's pair is written from the
//! same records at the same time, carried to the scanner by the core's geometry
//! (`gnssins_core::sensor`), so no product reads the trajectory back from its file. A
//! writer thread per file and part does the
//! writing (the kernel's page-cache work, about 2.8 s per GB on the development
//! machine), so it overlaps the filter on another core; at most [`IN_FLIGHT`] chunks wait.

use gnssins_core::filter::{SolutionSample, SolutionSink, SplitSolution};
use gnssins_core::sbet::{sbet_record, smrmsg_epochs, smrmsg_record, SBET_FIELDS, SMRMSG_FIELDS};
use gnssins_core::sensor::{sbet_record_at_sensor, smrmsg_record_at_sensor, Mount};
use gnssins_core::CoreError;
use std::fs::{File, OpenOptions};
use std::io::{Seek, SeekFrom, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;

/// Records per chunk written at once.
const CHUNK: usize = 8192;
/// Chunks handed to the writer thread and not yet written, at most.
const IN_FLIGHT: usize = 8;

/// A chunk of records and the byte offset in the file of its first one.
type Chunk<const W: usize> = (u64, Vec<[f64; W]>);

/// The thread that writes a file's chunks at their offsets, in the order sent (the
/// records' bytes as they are in memory on a little-endian machine, no copy).
struct Writer<const W: usize> {
    tx: Option<SyncSender<Chunk<W>>>,
    handle: Option<JoinHandle<std::io::Result<()>>>,
}

impl<const W: usize> Writer<W> {
    fn spawn(mut file: File) -> Self {
        let (tx, rx) = sync_channel::<Chunk<W>>(IN_FLIGHT);
        let handle = std::thread::spawn(move || {
            for (offset, records) in rx {
                file.seek(SeekFrom::Start(offset))?;
                if cfg!(target_endian = "little") {
                    file.write_all(bytemuck::cast_slice(records.as_flattened()))?;
                } else {
                    let le: Vec<u8> = records.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
                    file.write_all(&le)?;
                }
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
    fn send(&self, chunk: Chunk<W>) -> bool {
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

/// The records `range` of a file of fixed-size records, filled in increasing or
/// decreasing record order.
struct RecordFile<const W: usize> {
    writer: Writer<W>,
    path: PathBuf,
    range: Range<usize>,
    descending: bool,
    /// Position of `buf[0]`.
    first: usize,
    buf: Vec<[f64; W]>,
    written: usize,
}

impl<const W: usize> RecordFile<W> {
    /// Writes into the existing file `path` (created by [`BinaryProducts::create`]).
    fn open(path: &Path, range: Range<usize>, descending: bool) -> Result<Self, CoreError> {
        let file = OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(|e| io_error(path, &e))?;
        Ok(Self {
            writer: Writer::spawn(file),
            path: path.to_path_buf(),
            first: if descending {
                range.end.wrapping_sub(1)
            } else {
                range.start
            },
            range,
            descending,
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
        if position != expected || !self.range.contains(&position) {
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
        // The chunk goes to the writer as it is and a new one takes its place (a pool of
        // reused buffers instead showed 0.05 GB more peak RSS in two runs, about what the
        // peak varies by from run to run).
        let offset = (start * W * 8) as u64;
        let records = std::mem::replace(&mut self.buf, Vec::with_capacity(CHUNK));
        if !self.writer.send((offset, records)) {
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
        Ok(())
    }

    fn finish(&mut self) -> Result<(), CoreError> {
        self.flush()?;
        self.writer.join().map_err(|e| io_error(&self.path, &e))?;
        if self.written != self.range.len() {
            return Err(CoreError::Output(format!(
                "{}: {} of {} records written",
                self.path.display(),
                self.written,
                self.range.len()
            )));
        }
        Ok(())
    }
}

fn io_error(path: &Path, e: &std::io::Error) -> CoreError {
    CoreError::Output(format!("{}: {e}", path.display()))
}

/// A laser scanner's SBET and smrmsg, written beside the IMU's.
#[derive(Debug, Clone)]
pub struct Scanner {
    /// Its SBET file.
    pub sbet: PathBuf,
    /// Its smrmsg file.
    pub smrmsg: PathBuf,
    /// Where it sits on the platform.
    pub mount: Mount,
}

/// The SBET (every IMU epoch) and smrmsg (every `interval` s) files of one solution, and
/// those of its scanners, written in the two parts the core hands over
/// ([`SplitSolution`]).
pub struct BinaryProducts {
    sbet: Option<PathBuf>,
    smrmsg: Option<PathBuf>,
    scanners: Vec<Scanner>,
    n: usize,
    /// IMU epochs with an smrmsg record, increasing.
    smrmsg_at: Arc<Vec<usize>>,
}

impl BinaryProducts {
    /// Creates (empties) the files for a record of `n` epochs at `times`.
    pub fn create(
        sbet: Option<&Path>,
        smrmsg: Option<&Path>,
        scanners: Vec<Scanner>,
        interval_s: f64,
        n: usize,
        times: impl Iterator<Item = f64>,
    ) -> Result<Self, CoreError> {
        let own = [sbet, smrmsg].into_iter().flatten();
        let theirs = scanners.iter().flat_map(|s| [s.sbet.as_path(), s.smrmsg.as_path()]);
        for p in own.chain(theirs) {
            File::create(p).map_err(|e| io_error(p, &e))?;
        }
        Ok(Self {
            sbet: sbet.map(Path::to_path_buf),
            smrmsg: smrmsg.map(Path::to_path_buf),
            scanners,
            n,
            smrmsg_at: Arc::new(smrmsg_epochs(times, interval_s)),
        })
    }

    /// Removes the files (after a failed run).
    pub fn remove(self) {
        let theirs = self.scanners.into_iter().flat_map(|s| [s.sbet, s.smrmsg]);
        for p in [self.sbet, self.smrmsg].into_iter().flatten().chain(theirs) {
            let _ = std::fs::remove_file(p);
        }
    }
}

impl SplitSolution for BinaryProducts {
    fn split(&mut self, m: usize) -> Result<[Box<dyn SolutionSink + Send>; 2], CoreError> {
        let m = m.min(self.n);
        let j = self.smrmsg_at.partition_point(|&k| k < m);
        // A part without epochs (a forward solution's lower one, the upper one of passes
        // run one after the other) opens no file and starts no writer thread.
        let part = |epochs: Range<usize>, records: Range<usize>, descending: bool| -> Result<Part, CoreError> {
            let mut scanners = Vec::with_capacity(self.scanners.len());
            if !epochs.is_empty() {
                for s in &self.scanners {
                    scanners.push(ScannerPart {
                        sbet: RecordFile::open(&s.sbet, epochs.clone(), descending)?,
                        smrmsg: (!records.is_empty())
                            .then(|| RecordFile::open(&s.smrmsg, records.clone(), descending))
                            .transpose()?,
                        mount: s.mount,
                    });
                }
            }
            Ok(Part {
                scanners,
                sbet: self
                    .sbet
                    .as_deref()
                    .filter(|_| !epochs.is_empty())
                    .map(|p| RecordFile::open(p, epochs, descending))
                    .transpose()?,
                smrmsg: self
                    .smrmsg
                    .as_deref()
                    .filter(|_| !records.is_empty())
                    .map(|p| RecordFile::open(p, records.clone(), descending))
                    .transpose()?,
                cursor: if descending {
                    records.end.wrapping_sub(1)
                } else {
                    records.start
                },
                smrmsg_at: Arc::clone(&self.smrmsg_at),
                descending,
            })
        };
        let lower = part(0..m, 0..j, true)?;
        let upper = part(m..self.n, j..self.smrmsg_at.len(), false)?;
        Ok([Box::new(lower), Box::new(upper)])
    }
}

/// A scanner's files in one part.
struct ScannerPart {
    sbet: RecordFile<SBET_FIELDS>,
    smrmsg: Option<RecordFile<SMRMSG_FIELDS>>,
    mount: Mount,
}

/// The files' records of one part of the epochs.
struct Part {
    scanners: Vec<ScannerPart>,
    sbet: Option<RecordFile<SBET_FIELDS>>,
    smrmsg: Option<RecordFile<SMRMSG_FIELDS>>,
    smrmsg_at: Arc<Vec<usize>>,
    /// Next entry of `smrmsg_at` expected.
    cursor: usize,
    descending: bool,
}

impl SolutionSink for Part {
    fn sample(&mut self, s: &SolutionSample<'_>) -> Result<(), CoreError> {
        let rec = sbet_record(s);
        if let Some(f) = &mut self.sbet {
            f.push(s.index, rec)?;
        }
        for sc in &mut self.scanners {
            sc.sbet.push(s.index, sbet_record_at_sensor(&rec, &sc.mount))?;
        }
        if self.smrmsg_at.get(self.cursor) == Some(&s.index) {
            let msg = smrmsg_record(s);
            if let Some(f) = &mut self.smrmsg {
                f.push(self.cursor, msg)?;
            }
            for sc in &mut self.scanners {
                if let Some(f) = &mut sc.smrmsg {
                    f.push(self.cursor, smrmsg_record_at_sensor(&rec, &msg, &sc.mount))?;
                }
            }
            self.cursor = if self.descending {
                self.cursor.wrapping_sub(1)
            } else {
                self.cursor + 1
            };
        }
        Ok(())
    }

    fn wants_sigmas(&self, index: usize) -> bool {
        (self.smrmsg.is_some() || !self.scanners.is_empty()) && self.smrmsg_at.get(self.cursor) == Some(&index)
    }

    fn finish(&mut self) -> Result<(), CoreError> {
        if let Some(f) = &mut self.sbet {
            f.finish()?;
        }
        if let Some(f) = &mut self.smrmsg {
            f.finish()?;
        }
        for sc in &mut self.scanners {
            sc.sbet.finish()?;
            if let Some(f) = &mut sc.smrmsg {
                f.finish()?;
            }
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
    fn two_parts_written_at_once_land_in_order() {
        let dir = std::env::temp_dir().join(format!("gnssins-products-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let n = 3 * CHUNK + 17;
        for m in [0, CHUNK + 5, n] {
            let path = dir.join(format!("r{m}.bin"));
            File::create(&path).unwrap();
            let mut lower = RecordFile::<2>::open(&path, 0..m, true).unwrap();
            let mut upper = RecordFile::<2>::open(&path, m..n, false).unwrap();
            std::thread::scope(|s| {
                s.spawn(|| {
                    for k in (0..m).rev() {
                        lower.push(k, [k as f64, -(k as f64)]).unwrap();
                    }
                    lower.finish().unwrap();
                });
                s.spawn(|| {
                    for k in m..n {
                        upper.push(k, [k as f64, -(k as f64)]).unwrap();
                    }
                    upper.finish().unwrap();
                });
            });
            let v = read(&path);
            assert_eq!(v.len(), 2 * n);
            assert!(v.chunks_exact(2).enumerate().all(|(k, r)| r == [k as f64, -(k as f64)]));
        }
        let path = dir.join("bad.bin");
        File::create(&path).unwrap();
        let mut f = RecordFile::<1>::open(&path, 0..4, false).unwrap();
        f.push(0, [0.0]).unwrap();
        assert!(f.push(2, [0.0]).is_err());
        assert!(f.finish().is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
