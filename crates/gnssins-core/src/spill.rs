//! A last-in first-out store of fixed-width `f64` records that keeps its newest records in
//! memory and moves the oldest to an anonymous temporary file beyond a memory budget.
//!
//! The smoother ([`crate::smoother`]) stores one pass and reads it back from the other
//! pass, which runs the opposite way in time: the record stored last is needed first, so
//! a stack fits, and its oldest records — the ones needed last — are the ones that can
//! wait on disk. Records go in chunks; only whole chunks are written and read, at their
//! place in the file, so a record comes back bit for bit. The owner decides at each push
//! whether the stack may take more memory ([`SpillStack::push`]), so several stacks can
//! share one budget. The file (created in the system's temporary folder,
//! `TMPDIR` on Unix, only when the budget is first exceeded) has no name and disappears
//! with the store (closed on a thread of its own: freeing its cached pages takes time).

use crate::CoreError;
use std::collections::VecDeque;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};

/// Records per chunk.
pub const CHUNK_RECORDS: usize = 4096;

/// The stack; see the module docs.
#[derive(Debug)]
pub struct SpillStack {
    width: usize,
    /// Chunks in memory, oldest first; all full but the last.
    chunks: VecDeque<Vec<f64>>,
    /// An emptied chunk kept for reuse.
    spare: Option<Vec<f64>>,
    /// Full chunks in the file: the oldest `spilled` chunks of the stack.
    spilled: usize,
    file: Option<File>,
    len: usize,
    /// Largest number of chunks the file held.
    peak_spilled: usize,
}

impl SpillStack {
    /// An empty stack of records of `width` values.
    pub fn new(width: usize) -> Self {
        Self {
            width: width.max(1),
            chunks: VecDeque::new(),
            spare: None,
            spilled: 0,
            file: None,
            len: 0,
            peak_spilled: 0,
        }
    }

    /// Number of records.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the stack is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Values per record (what [`SpillStack::push`] and [`SpillStack::pop`] take).
    pub fn width(&self) -> usize {
        self.width
    }

    /// The most bytes the temporary file held.
    pub fn peak_spilled_bytes(&self) -> usize {
        self.peak_spilled * self.chunk_bytes()
    }

    /// Bytes of one chunk.
    pub fn chunk_bytes(&self) -> usize {
        self.chunk_values() * 8
    }

    /// Bytes of the chunks held in memory (spare included).
    pub fn memory_bytes(&self) -> usize {
        (self.chunks.len() + usize::from(self.spare.is_some())) * self.chunk_bytes()
    }

    fn chunk_values(&self) -> usize {
        CHUNK_RECORDS * self.width
    }

    fn fresh_chunk(&mut self) -> Vec<f64> {
        let mut c = self
            .spare
            .take()
            .unwrap_or_else(|| Vec::with_capacity(self.chunk_values()));
        c.clear();
        c
    }

    fn file(&mut self) -> Result<&mut File, CoreError> {
        if self.file.is_none() {
            self.file = Some(tempfile::tempfile().map_err(|e| spill_error("create", &e))?);
        }
        Ok(self.file.as_mut().expect("created above"))
    }

    /// Pushes one record of [`SpillStack::width`] values. When it needs a new chunk and
    /// may not `grow`, the oldest chunk in memory goes to the file to make room.
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] for a record of another width; [`CoreError::Output`]
    /// when the temporary file cannot be written.
    pub fn push(&mut self, record: &[f64], grow: bool) -> Result<(), CoreError> {
        if record.len() != self.width {
            return Err(CoreError::InvalidParameter {
                name: "spill store",
                reason: format!("record of {} values, expected {}", record.len(), self.width),
            });
        }
        let full = self.chunks.back().is_none_or(|c| c.len() == self.chunk_values());
        if full {
            let chunk = if !grow && !self.chunks.is_empty() {
                // The oldest chunk in memory goes to its place in the file.
                let mut oldest = self.chunks.pop_front().expect("max_chunks >= 1");
                let offset = (self.spilled * self.chunk_values() * 8) as u64;
                let file = self.file()?;
                file.seek(SeekFrom::Start(offset))
                    .and_then(|_| file.write_all(bytemuck::cast_slice(&oldest)))
                    .map_err(|e| spill_error("write", &e))?;
                self.spilled += 1;
                self.peak_spilled = self.peak_spilled.max(self.spilled);
                oldest.clear();
                oldest
            } else {
                self.fresh_chunk()
            };
            self.chunks.push_back(chunk);
        }
        self.chunks.back_mut().expect("pushed above").extend_from_slice(record);
        self.len += 1;
        Ok(())
    }

    /// Pops the newest record into `out` ([`SpillStack::width`] values); false when the
    /// stack is empty.
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] for an `out` of another width; [`CoreError::Output`]
    /// when the temporary file cannot be read.
    pub fn pop(&mut self, out: &mut [f64]) -> Result<bool, CoreError> {
        if out.len() != self.width {
            return Err(CoreError::InvalidParameter {
                name: "spill store",
                reason: format!("record of {} values, expected {}", out.len(), self.width),
            });
        }
        if self.len == 0 {
            return Ok(false);
        }
        if self.chunks.is_empty() {
            // The newest chunk on disk comes back.
            let mut chunk = self.fresh_chunk();
            chunk.resize(self.chunk_values(), 0.0);
            self.spilled -= 1;
            let offset = (self.spilled * self.chunk_values() * 8) as u64;
            let file = self.file()?;
            file.seek(SeekFrom::Start(offset))
                .and_then(|_| file.read_exact(bytemuck::cast_slice_mut(&mut chunk)))
                .map_err(|e| spill_error("read", &e))?;
            self.chunks.push_back(chunk);
        }
        let chunk = self.chunks.back_mut().expect("non-empty");
        let start = chunk.len() - self.width;
        out.copy_from_slice(&chunk[start..]);
        chunk.truncate(start);
        if chunk.is_empty() {
            self.spare = self.chunks.pop_back();
        }
        self.len -= 1;
        Ok(true)
    }
}

impl Drop for SpillStack {
    /// Closing the temporary file frees its pages of the page cache, about 0.1 s per GB
    /// on the single core of the caller: that is left to a thread of its own, so the
    /// caller goes on (inline when no thread can be started).
    fn drop(&mut self) {
        if let Some(file) = self.file.take() {
            let _ = std::thread::Builder::new()
                .name("spill-close".into())
                .spawn(move || drop(file));
        }
    }
}

fn spill_error(what: &str, e: &std::io::Error) -> CoreError {
    CoreError::Output(format!(
        "smoother: cannot {what} its temporary store in {} ({e}); set TMPDIR to a folder with room",
        std::env::temp_dir().display()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(k: usize, width: usize) -> Vec<f64> {
        (0..width).map(|j| (k * width + j) as f64 * 1.000_000_1 + 0.1).collect()
    }

    #[test]
    fn records_come_back_last_in_first_out_bit_for_bit_through_the_file() {
        let width = 5;
        // Room for two chunks: most of the 10.5 chunks go through the file.
        let mut s = SpillStack::new(width);
        let room = |s: &SpillStack| s.memory_bytes() < 2 * s.chunk_bytes();
        let n = 10 * CHUNK_RECORDS + CHUNK_RECORDS / 2;
        for k in 0..n {
            s.push(&record(k, width), room(&s)).unwrap();
        }
        assert!(s.memory_bytes() <= 3 * s.chunk_bytes());
        assert_eq!(s.len(), n);
        assert!(s.peak_spilled_bytes() >= 8 * CHUNK_RECORDS * width * 8);
        let mut out = vec![0.0; width];
        // Pushes and pops mixed: half a chunk back, three chunks more, then everything.
        for k in (n - CHUNK_RECORDS / 2..n).rev() {
            assert!(s.pop(&mut out).unwrap());
            assert_eq!(out, record(k, width));
        }
        let m = n - CHUNK_RECORDS / 2;
        for k in m..m + 3 * CHUNK_RECORDS {
            s.push(&record(k, width), room(&s)).unwrap();
        }
        for k in (0..m + 3 * CHUNK_RECORDS).rev() {
            assert!(s.pop(&mut out).unwrap(), "record {k}");
            assert_eq!(out, record(k, width), "record {k}");
        }
        assert!(s.is_empty());
        assert!(!s.pop(&mut out).unwrap());
        assert!(s.push(&[1.0], true).is_err());
        assert!(s.pop(&mut [0.0; 2]).is_err());
    }

    #[test]
    fn a_stack_allowed_to_grow_keeps_everything_in_memory() {
        let mut s = SpillStack::new(3);
        for k in 0..3 * CHUNK_RECORDS {
            s.push(&record(k, 3), true).unwrap();
        }
        assert_eq!(s.peak_spilled_bytes(), 0);
        assert!(s.file.is_none());
        let mut out = [0.0; 3];
        assert!(s.pop(&mut out).unwrap());
        assert_eq!(out.to_vec(), record(3 * CHUNK_RECORDS - 1, 3));
    }
}
