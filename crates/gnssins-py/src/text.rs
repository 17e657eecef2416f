//! Fast reading of numeric text tables (IMU records of millions of lines): one pass over
//! the file through a buffered reader, every value parsed by the standard library, every
//! refusal naming the line. No table is held as text.

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::Path;

/// A table of numbers, row-major, with the file line of every row.
pub struct Table {
    /// `rows x columns` values.
    pub values: Vec<f64>,
    /// Number of columns.
    pub columns: usize,
    /// 1-based line number of every row.
    pub lines: Vec<u32>,
}

/// A refusal: the line (0 when the whole file is meant) and what is wrong.
pub type TableError = (u32, String);

/// How the table is laid out.
pub struct Layout<'a> {
    /// Field separator; `None`: runs of whitespace.
    pub delimiter: Option<u8>,
    /// Lines skipped at the start (headers).
    pub skip_lines: usize,
    /// Lines whose first non-blank byte is one of these are comments.
    pub comments: &'a [u8],
    /// Expected number of fields; `None`: that of the first data line.
    pub columns: Option<usize>,
}

/// Reads the numeric table at `path`.
///
/// # Errors
/// The line and the reason for a missing file, non-text bytes, a wrong number of
/// fields, a field that is not a number or not finite, or a file without data lines.
pub fn read_table(path: &Path, layout: &Layout<'_>) -> Result<Table, TableError> {
    let file = File::open(path).map_err(|e| (0, e.to_string()))?;
    let size = file.metadata().map(|m| m.len()).unwrap_or(0) as usize;
    let mut reader = BufReader::with_capacity(1 << 20, file);
    let mut buf = Vec::with_capacity(256);
    let mut values = Vec::with_capacity(size / 12);
    let mut lines = Vec::with_capacity(size / 80);
    let mut columns = layout.columns;
    let mut lineno: u32 = 0;
    loop {
        buf.clear();
        let n = reader
            .read_until(b'\n', &mut buf)
            .map_err(|e| (lineno + 1, e.to_string()))?;
        if n == 0 {
            break;
        }
        lineno += 1;
        if (lineno as usize) <= layout.skip_lines {
            continue;
        }
        let text = std::str::from_utf8(&buf).map_err(|_| (lineno, "not a text line (invalid UTF-8)".to_string()))?;
        let text = text.trim();
        if text.is_empty() || layout.comments.contains(&text.as_bytes()[0]) {
            continue;
        }
        let start = values.len();
        let mut push = |k: usize, field: &str| -> Result<(), TableError> {
            let v: f64 = field
                .trim()
                .parse()
                .map_err(|_| (lineno, format!("not a number in field {}: {:?}", k + 1, field.trim())))?;
            if !v.is_finite() {
                return Err((
                    lineno,
                    format!("non-finite value in field {}: {:?}", k + 1, field.trim()),
                ));
            }
            values.push(v);
            Ok(())
        };
        match layout.delimiter {
            Some(d) => {
                for (k, field) in text.split(d as char).enumerate() {
                    push(k, field)?;
                }
            }
            None => {
                for (k, field) in text.split_ascii_whitespace().enumerate() {
                    push(k, field)?;
                }
            }
        }
        let found = values.len() - start;
        match columns {
            None => columns = Some(found),
            Some(c) if c != found => {
                return Err((lineno, format!("expected {c} fields, found {found}")));
            }
            Some(_) => {}
        }
        lines.push(lineno);
    }
    let Some(columns) = columns.filter(|_| !lines.is_empty()) else {
        return Err((0, "no data lines".into()));
    };
    Ok(Table { values, columns, lines })
}

/// How one column is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Fixed point with this many decimals.
    Fixed(usize),
    /// Scientific with this many decimals.
    Exp(usize),
}

impl Format {
    /// `"f6"` (fixed, 6 decimals) or `"e15"` (scientific, 15 decimals).
    pub fn parse(text: &str) -> Option<Self> {
        let (kind, digits) = text.split_at(1.min(text.len()));
        let n: usize = digits.parse().ok().filter(|n| *n <= 17)?;
        match kind {
            "f" => Some(Self::Fixed(n)),
            "e" => Some(Self::Exp(n)),
            _ => None,
        }
    }
}

/// Writes a row-major table, one row per line, fields separated by `delimiter`.
///
/// # Errors
/// The I/O error, as text.
pub fn write_table(path: &Path, values: &[f64], formats: &[Format], delimiter: char) -> Result<(), String> {
    let file = File::create(path).map_err(|e| e.to_string())?;
    let mut w = BufWriter::with_capacity(1 << 20, file);
    let cols = formats.len().max(1);
    for row in values.chunks_exact(cols) {
        for (k, (v, f)) in row.iter().zip(formats).enumerate() {
            if k > 0 {
                write!(w, "{delimiter}").map_err(|e| e.to_string())?;
            }
            match f {
                Format::Fixed(p) => write!(w, "{v:.p$}"),
                Format::Exp(p) => write!(w, "{v:.p$e}"),
            }
            .map_err(|e| e.to_string())?;
        }
        w.write_all(b"\n").map_err(|e| e.to_string())?;
    }
    w.flush().map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str, layout: &Layout<'_>) -> Result<Table, TableError> {
        let dir = std::env::temp_dir().join(format!("gnssins-text-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(format!("t{}.txt", text.len()));
        std::fs::write(&p, text).unwrap();
        let r = read_table(&p, layout);
        std::fs::remove_file(&p).unwrap();
        r
    }

    const WS: Layout<'static> = Layout {
        delimiter: None,
        skip_lines: 0,
        comments: b"#%",
        columns: None,
    };

    #[test]
    fn reads_numbers_skipping_comments_and_blank_lines() {
        let t = table("# head\n1 2.5  3e-3\n\n  % c\n4\t5 6\r\n", &WS).unwrap();
        assert_eq!(t.columns, 3);
        assert_eq!(t.values, vec![1.0, 2.5, 3e-3, 4.0, 5.0, 6.0]);
        assert_eq!(t.lines, vec![2, 5]);
        let csv = Layout {
            delimiter: Some(b','),
            skip_lines: 1,
            ..WS
        };
        let t = table("a,b\n1, 2\n3 ,4\n", &csv).unwrap();
        assert_eq!((t.values, t.lines), (vec![1.0, 2.0, 3.0, 4.0], vec![2, 3]));
    }

    #[test]
    fn refusals_name_the_line() {
        assert_eq!(
            table("1 2\n3\n", &WS).err().unwrap(),
            (2, "expected 2 fields, found 1".into())
        );
        assert_eq!(table("1 2\nx y\n", &WS).err().unwrap().0, 2);
        assert!(table("1 nan\n", &WS).err().unwrap().1.contains("non-finite"));
        assert!(table("1 inf\n", &WS).err().unwrap().1.contains("non-finite"));
        assert_eq!(table("# only\n", &WS).err().unwrap(), (0, "no data lines".into()));
        assert_eq!(table("", &WS).err().unwrap().1, "no data lines");
        let four = Layout { columns: Some(4), ..WS };
        assert_eq!(table("1 2 3\n", &four).err().unwrap().0, 1);
    }

    #[test]
    fn written_tables_read_back() {
        let dir = std::env::temp_dir().join(format!("gnssins-write-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("w.txt");
        let v = [
            345600.123456,
            1.2345678901234567e-7,
            -9.80665e-2,
            345600.133456,
            -3.0e-9,
            0.0,
        ];
        let f = [Format::parse("f6").unwrap(), Format::Exp(15), Format::Exp(15)];
        write_table(&p, &v, &f, ' ').unwrap();
        let t = read_table(&p, &WS).unwrap();
        assert_eq!(t.columns, 3);
        for (a, b) in t.values.iter().zip(v) {
            assert!(
                (a - b).abs() <= 1e-15 * b.abs().max(1e-300) || (a - b).abs() < 1e-6,
                "{a} {b}"
            );
        }
        assert_eq!(Format::parse("x3"), None);
        assert_eq!(Format::parse("e99"), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
