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
use std::sync::{Arc, Mutex};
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
    /// The SBET records (IMU epochs) and smrmsg records (their numbers) the events need,
    /// increasing ([`EventRecords`]).
    keep_sbet: Vec<usize>,
    keep_smrmsg: Vec<usize>,
    /// What the parts kept, handed over as each finishes.
    kept: Arc<Mutex<EventRecords>>,
}

/// The records of the solution around event times (camera exposures), kept as the parts
/// write them so that no product reads the SBET back: for each event the two SBET records
/// that bracket it and one more on each side (the attitude's central differences), the
/// two smrmsg records that bracket it, and the first and last record of each file (the
/// trajectory's span). Exactly the records of the files: interpolating them gives what
/// interpolating the files gives.
#[derive(Debug, Clone, Default)]
pub struct EventRecords {
    /// SBET records in time order.
    pub sbet: Vec<[f64; SBET_FIELDS]>,
    /// smrmsg records in time order.
    pub smrmsg: Vec<[f64; SMRMSG_FIELDS]>,
    sbet_at: Vec<usize>,
    smrmsg_at: Vec<usize>,
}

impl EventRecords {
    fn absorb(&mut self, other: EventRecords) {
        self.sbet_at.extend(other.sbet_at);
        self.sbet.extend(other.sbet);
        self.smrmsg_at.extend(other.smrmsg_at);
        self.smrmsg.extend(other.smrmsg);
    }

    /// The records sorted by their place in the files.
    fn sorted(mut self) -> Self {
        fn order<const W: usize>(at: &mut [usize], recs: &mut Vec<[f64; W]>) {
            let mut pairs: Vec<(usize, [f64; W])> = at.iter().copied().zip(recs.drain(..)).collect();
            pairs.sort_by_key(|p| p.0);
            for (k, (i, r)) in pairs.into_iter().enumerate() {
                at[k] = i;
                recs.push(r);
            }
        }
        order(&mut self.sbet_at, &mut self.sbet);
        order(&mut self.smrmsg_at, &mut self.smrmsg);
        self
    }
}

/// The positions `0..len` whose records interpolate `events` (times, any order; NaN left
/// out): for each, the last position at or before it (within `0..len - 1`) and the next,
/// `extra` more on each side, and the first and last position; sorted, each once.
fn bracketing(len: usize, time: impl Fn(usize) -> f64, events: &[f64], extra: usize) -> Vec<usize> {
    if len == 0 {
        return Vec::new();
    }
    let mut out = vec![0, len - 1];
    for &t in events.iter().filter(|t| t.is_finite()) {
        // The first position after t, by bisection.
        let (mut lo, mut hi) = (0, len);
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            if time(mid) <= t {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        let k = lo.saturating_sub(1).min(len.saturating_sub(2));
        out.extend(k.saturating_sub(extra)..=(k + 1 + extra).min(len - 1));
    }
    out.sort_unstable();
    out.dedup();
    out
}

impl BinaryProducts {
    /// Creates (empties) the files for a record of `n` epochs, epoch `k` at `time(k)`
    /// (increasing), and keeps the records that `events` (times) need ([`EventRecords`]).
    pub fn create(
        sbet: Option<&Path>,
        smrmsg: Option<&Path>,
        scanners: Vec<Scanner>,
        interval_s: f64,
        n: usize,
        time: impl Fn(usize) -> f64,
        events: &[f64],
    ) -> Result<Self, CoreError> {
        let own = [sbet, smrmsg].into_iter().flatten();
        let theirs = scanners.iter().flat_map(|s| [s.sbet.as_path(), s.smrmsg.as_path()]);
        for p in own.chain(theirs) {
            File::create(p).map_err(|e| io_error(p, &e))?;
        }
        let smrmsg_at = smrmsg_epochs((0..n).map(&time), interval_s);
        let (keep_sbet, keep_smrmsg) = if events.is_empty() {
            (Vec::new(), Vec::new())
        } else {
            (
                bracketing(n, &time, events, 1),
                bracketing(smrmsg_at.len(), |j| time(smrmsg_at[j]), events, 0),
            )
        };
        Ok(Self {
            sbet: sbet.map(Path::to_path_buf),
            smrmsg: smrmsg.map(Path::to_path_buf),
            scanners,
            n,
            smrmsg_at: Arc::new(smrmsg_at),
            keep_sbet,
            keep_smrmsg,
            kept: Arc::new(Mutex::new(EventRecords::default())),
        })
    }

    /// The records the events needed, in time order (after the run).
    pub fn event_records(&self) -> EventRecords {
        let mut kept = self.kept.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        std::mem::take(&mut *kept).sorted()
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
            // The kept records of this part, in the order it meets them.
            let wanted = |keep: &[usize], range: &Range<usize>| -> Vec<usize> {
                let mut w: Vec<usize> = keep.iter().copied().filter(|k| range.contains(k)).collect();
                if descending {
                    w.reverse();
                }
                w
            };
            let keep = Keep {
                sbet: wanted(&self.keep_sbet, &epochs),
                smrmsg: wanted(&self.keep_smrmsg, &records),
                cursor: [0, 0],
                kept: EventRecords::default(),
                shared: Arc::clone(&self.kept),
            };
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
                keep,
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
    keep: Keep,
}

/// The records a part keeps for the events: wanted SBET epochs and smrmsg record numbers
/// in the order the part meets them, the next of each, what it kept so far.
struct Keep {
    sbet: Vec<usize>,
    smrmsg: Vec<usize>,
    cursor: [usize; 2],
    kept: EventRecords,
    shared: Arc<Mutex<EventRecords>>,
}

impl SolutionSink for Part {
    fn sample(&mut self, s: &SolutionSample<'_>) -> Result<(), CoreError> {
        let rec = sbet_record(s);
        if let Some(f) = &mut self.sbet {
            f.push(s.index, rec)?;
        }
        let k = &mut self.keep;
        if k.sbet.get(k.cursor[0]) == Some(&s.index) {
            k.kept.sbet.push(rec);
            k.kept.sbet_at.push(s.index);
            k.cursor[0] += 1;
        }
        for sc in &mut self.scanners {
            sc.sbet.push(s.index, sbet_record_at_sensor(&rec, &sc.mount))?;
        }
        if self.smrmsg_at.get(self.cursor) == Some(&s.index) {
            let msg = smrmsg_record(s);
            if let Some(f) = &mut self.smrmsg {
                f.push(self.cursor, msg)?;
            }
            let k = &mut self.keep;
            if k.smrmsg.get(k.cursor[1]) == Some(&self.cursor) {
                k.kept.smrmsg.push(msg);
                k.kept.smrmsg_at.push(self.cursor);
                k.cursor[1] += 1;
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
        (self.smrmsg.is_some() || !self.scanners.is_empty() || !self.keep.smrmsg.is_empty())
            && self.smrmsg_at.get(self.cursor) == Some(&index)
    }

    fn finish(&mut self) -> Result<(), CoreError> {
        let kept = std::mem::take(&mut self.keep.kept);
        self.keep
            .shared
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .absorb(kept);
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

    #[test]
    fn events_keep_their_bracketing_records_and_the_ends() {
        let t = |k: usize| 10.0 + k as f64;
        // 12.5 s lies between positions 2 and 3: 1..=4; 25 s is position 15: 14..=17;
        // before and after the span: the first / last interval; NaN ignored; the ends
        // always.
        let k = bracketing(30, t, &[12.5, 25.0, f64::NAN, 1.0, 99.0], 1);
        assert_eq!(k, vec![0, 1, 2, 3, 4, 14, 15, 16, 17, 27, 28, 29]);
        assert_eq!(bracketing(30, t, &[12.5], 0), vec![0, 2, 3, 29]);
        assert_eq!(bracketing(1, t, &[12.5], 1), vec![0]);
        assert!(bracketing(0, t, &[12.5], 1).is_empty());
    }
}
