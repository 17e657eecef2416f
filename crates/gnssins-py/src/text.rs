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
    /// Partial first or last records left out: their line and what was wrong.
    pub dropped: Vec<(u32, String)>,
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
    /// The first two fields are a calendar date and time of day, `yyyy/mm/dd
    /// hh:mm:ss.f` (RTKLIB's solution files): they become three values, the days since
    /// the start of GPS time (1980-01-06), the whole seconds of the day and the
    /// microseconds (further decimals cut), so a date is exact to the microsecond.
    pub calendar: bool,
}

impl Layout<'_> {
    /// The data text of a line, or `None` for a blank or comment line.
    fn data<'t>(&self, text: &'t str) -> Option<&'t str> {
        let text = text.trim();
        (!text.is_empty() && !self.comments.contains(&text.as_bytes()[0])).then_some(text)
    }

    /// Parses the fields of a data line into `row` (cleared first).
    fn parse(&self, text: &str, row: &mut Vec<f64>) -> Result<(), String> {
        row.clear();
        match self.delimiter {
            Some(d) => self.parse_fields(text.split(d as char), row),
            None => self.parse_fields(text.split_ascii_whitespace(), row),
        }
    }

    fn parse_fields<'t>(&self, fields: impl Iterator<Item = &'t str>, row: &mut Vec<f64>) -> Result<(), String> {
        let mut fields = fields.map(str::trim).enumerate();
        if self.calendar {
            let date = fields.next().map_or("", |(_, f)| f);
            let days =
                days_since_gps_epoch(date).ok_or_else(|| format!("not a date (yyyy/mm/dd) in field 1: {date:?}"))?;
            let time = fields.next().map_or("", |(_, f)| f);
            let (seconds, micro) =
                time_of_day(time).ok_or_else(|| format!("not a time (hh:mm:ss.f) in field 2: {time:?}"))?;
            row.extend_from_slice(&[days as f64, seconds as f64, micro as f64]);
        }
        fields.try_for_each(|(k, field)| {
            let v: f64 = field
                .parse()
                .map_err(|_| format!("not a number in field {}: {field:?}", k + 1))?;
            if !v.is_finite() {
                return Err(format!("non-finite value in field {}: {field:?}", k + 1));
            }
            row.push(v);
            Ok(())
        })
    }
}

/// Days from 1980-01-06 to `yyyy/mm/dd` (proleptic Gregorian), `None` for anything else.
fn days_since_gps_epoch(date: &str) -> Option<i64> {
    let mut parts = date.split('/');
    let mut next = |digits: std::ops::RangeInclusive<usize>| -> Option<i64> {
        let p = parts.next()?;
        (digits.contains(&p.len()) && p.bytes().all(|b| b.is_ascii_digit())).then(|| p.parse().ok())?
    };
    let (y, m, d) = (next(4..=4)?, next(1..=2)?, next(1..=2)?);
    if parts.next().is_some() || !(1..=12).contains(&m) {
        return None;
    }
    let leap = (y % 4 == 0 && y % 100 != 0) || y % 400 == 0;
    let month_days = [31, if leap { 29 } else { 28 }, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31];
    if d < 1 || d > month_days[(m - 1) as usize] {
        return None;
    }
    Some(days_from_civil(y, m, d) - days_from_civil(1980, 1, 6))
}

/// Days from 1970-01-01 to a proleptic Gregorian date (the era-based count of
/// H. Hinnant's "chrono-compatible low-level date algorithms").
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Whole seconds of the day and microseconds (decimals beyond six cut) of `hh:mm:ss.f`,
/// `None` for anything else (a fraction is required, as RTKLIB writes it).
fn time_of_day(time: &str) -> Option<(i64, i64)> {
    let b = time.as_bytes();
    let two = |i: usize| -> Option<i64> {
        let (h, l) = (*b.get(i)?, *b.get(i + 1)?);
        (h.is_ascii_digit() && l.is_ascii_digit()).then(|| i64::from(h - b'0') * 10 + i64::from(l - b'0'))
    };
    let (hh, mm, ss) = (two(0)?, two(3)?, two(6)?);
    let frac = b.get(9..)?;
    if b[2] != b':' || b[5] != b':' || b[8] != b'.' || frac.is_empty() || !frac.iter().all(u8::is_ascii_digit) {
        return None;
    }
    if hh > 23 || mm > 59 || ss > 59 {
        return None;
    }
    let micro = frac
        .iter()
        .chain(std::iter::repeat(&b'0'))
        .take(6)
        .fold(0, |acc, &c| acc * 10 + i64::from(c - b'0'));
    Some((hh * 3600 + mm * 60 + ss, micro))
}

/// Reads the numeric table at `path`.
///
/// Loggers start and stop mid-record: a first data line that does not parse or whose
/// field count is not the record's (`columns`, else that of the next two lines when they
/// agree), and a last data line that does not parse or has the wrong field count, are
/// left out and listed in [`Table::dropped`]. A damaged line anywhere else is refused.
///
/// # Errors
/// The line and the reason for a missing file, non-text bytes, a wrong number of
/// fields, a field that is not a number or not finite, or a file without data lines.
pub fn read_table(path: &Path, layout: &Layout<'_>) -> Result<Table, TableError> {
    let file = File::open(path).map_err(|e| (0, e.to_string()))?;
    let size = file.metadata().map(|m| m.len()).unwrap_or(0) as usize;
    let mut reader = BufReader::with_capacity(1 << 20, file);
    let mut buf = Vec::with_capacity(256);
    let mut t = Table {
        values: Vec::with_capacity(size / 12),
        columns: 0,
        lines: Vec::with_capacity(size / 80),
        dropped: Vec::new(),
    };
    let mut columns = layout.columns;
    let mut row = Vec::with_capacity(16);
    // The first data lines wait until the record's field count is known.
    let mut head: Vec<(u32, Result<Vec<f64>, String>)> = Vec::new();
    let mut settled = false;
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
        let Some(text) = layout.data(text) else {
            continue;
        };
        let parsed = layout.parse(text, &mut row);
        if !settled {
            head.push((lineno, parsed.map(|_| row.clone())));
            if head.len() < HEAD_LINES {
                continue;
            }
            settled = true;
            if settle(&mut t, &mut columns, &head, || {
                rest_has_data(&mut reader, layout, lineno)
            })? {
                break;
            }
            continue;
        }
        let wrong = field_error(&parsed, &row, columns);
        if let Some(msg) = wrong {
            // Only the last data line may be partial.
            if rest_has_data(&mut reader, layout, lineno)? {
                return Err((lineno, msg));
            }
            t.dropped.push((lineno, format!("partial last record ({msg})")));
            break;
        }
        t.values.extend_from_slice(&row);
        t.lines.push(lineno);
    }
    if !settled {
        settle(&mut t, &mut columns, &head, || Ok(false))?;
    }
    match columns.filter(|_| !t.lines.is_empty()) {
        Some(c) => t.columns = c,
        None => return Err((0, "no data lines".into())),
    }
    Ok(t)
}

/// Data lines read before the record's field count is decided.
const HEAD_LINES: usize = 3;

/// What is wrong with a parsed line for a record of `columns` fields.
fn field_error(parsed: &Result<(), String>, row: &[f64], columns: Option<usize>) -> Option<String> {
    match (parsed, columns) {
        (Err(e), _) => Some(e.clone()),
        (Ok(()), Some(c)) if c != row.len() => Some(format!("expected {c} fields, found {}", row.len())),
        _ => None,
    }
}

/// Decides the field count from the first data lines (`head`, in file order), drops a
/// partial first line, then takes the others as any line; `more` tells whether data
/// follows `head`. Returns whether reading stops (a partial last line was dropped).
fn settle(
    t: &mut Table,
    columns: &mut Option<usize>,
    head: &[(u32, Result<Vec<f64>, String>)],
    more: impl FnOnce() -> Result<bool, TableError>,
) -> Result<bool, TableError> {
    let count = |k: usize| head.get(k).and_then(|(_, r)| r.as_ref().ok()).map(Vec::len);
    if columns.is_none() {
        *columns = match (count(0), count(1), count(2)) {
            (_, Some(b), Some(c)) if b == c => Some(b),
            (Some(a), b, c) if Some(a) == b || Some(a) == c || head.len() == 1 => Some(a),
            (a, b, _) => b.or(a),
        };
    }
    let Some(((l1, first), rest)) = head.split_first() else {
        return Ok(false);
    };
    let split = |r: &Result<Vec<f64>, String>| match r {
        Ok(v) => (Ok(()), v.clone()),
        Err(e) => (Err(e.clone()), Vec::new()),
    };
    let (parsed, row) = split(first);
    match field_error(&parsed, &row, *columns) {
        None => {
            t.values.extend_from_slice(&row);
            t.lines.push(*l1);
        }
        Some(msg) if !rest.is_empty() => t.dropped.push((*l1, format!("partial first record ({msg})"))),
        Some(msg) => return Err((*l1, msg)),
    }
    let mut more = Some(more);
    for (k, (l, r)) in rest.iter().enumerate() {
        let (parsed, row) = split(r);
        if let Some(msg) = field_error(&parsed, &row, *columns) {
            let last = k + 1 == rest.len() && !more.take().map_or(Ok(false), |f| f())?;
            if !last {
                return Err((*l, msg));
            }
            t.dropped.push((*l, format!("partial last record ({msg})")));
            return Ok(true);
        }
        t.values.extend_from_slice(&row);
        t.lines.push(*l);
    }
    Ok(false)
}

/// Whether a data line follows (read to the end of the file).
fn rest_has_data(reader: &mut impl BufRead, layout: &Layout<'_>, lineno: u32) -> Result<bool, TableError> {
    let mut buf = Vec::new();
    loop {
        buf.clear();
        if reader
            .read_until(b'\n', &mut buf)
            .map_err(|e| (lineno + 1, e.to_string()))?
            == 0
        {
            return Ok(false);
        }
        if layout.data(&String::from_utf8_lossy(&buf)).is_some() {
            return Ok(true);
        }
    }
}

/// How one column is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Fixed point with this many decimals.
    Fixed(usize),
    /// Scientific with this many decimals.
    Exp(usize),
    /// This many significant digits, fixed or scientific by the size, trailing zeros
    /// dropped: C's (and Python's) `%.Ng`.
    General(usize),
    /// The value is an index into the table's labels; the label is written.
    Label,
}

impl Format {
    /// `"f6"` (fixed, 6 decimals), `"e15"` (scientific, 15 decimals), `"g6"` (6
    /// significant digits, as `%.6g`) or `"l"` (a label by index).
    pub fn parse(text: &str) -> Option<Self> {
        if text == "l" {
            return Some(Self::Label);
        }
        let (kind, digits) = text.split_at(1.min(text.len()));
        let n: usize = digits.parse().ok().filter(|n| *n <= 17)?;
        match kind {
            "f" => Some(Self::Fixed(n)),
            "e" => Some(Self::Exp(n)),
            "g" if n >= 1 => Some(Self::General(n)),
            _ => None,
        }
    }
}

/// `v` as C's `%.{p}g` writes it (`p >= 1`): scientific when the decimal exponent `X`
/// of `v` rounded to `p` digits is below -4 or at least `p`, else fixed with `p - 1 - X`
/// decimals; trailing zeros and a trailing point dropped; the exponent signed, at least
/// two digits.
pub fn general(v: f64, p: usize) -> String {
    if !v.is_finite() {
        return if v.is_nan() {
            "nan".into()
        } else if v > 0.0 {
            "inf".into()
        } else {
            "-inf".into()
        };
    }
    let sci = format!("{v:.*e}", p - 1);
    let (mantissa, exp) = sci.split_once('e').expect("Rust writes an exponent");
    let x: i32 = exp.parse().expect("an integer exponent");
    let trim = |t: &str| -> String {
        if t.contains('.') {
            t.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            t.to_string()
        }
    };
    if x < -4 || x >= p as i32 {
        let sign = if x < 0 { '-' } else { '+' };
        format!("{}e{sign}{:02}", trim(mantissa), x.abs())
    } else {
        let decimals = (p as i32 - 1 - x).max(0) as usize;
        trim(&format!("{v:.decimals$}"))
    }
}

/// `|v| 10^p` rounded to an integer (the exact binary value, half to even), or `None`
/// for non-finite values, more than 17 decimals, or a result from 2^64 up.
///
/// `|v| 10^p = m 5^p 2^(e + p)` for `v = m 2^e` is an exact integer in 128 bits, shifted
/// and rounded exactly.
fn scaled_integer(v: f64, p: usize) -> Option<u64> {
    if !v.is_finite() || p > 17 {
        return None;
    }
    let bits = v.to_bits();
    let exp_bits = ((bits >> 52) & 0x7ff) as i32;
    let frac = bits & ((1u64 << 52) - 1);
    let (m, e) = if exp_bits == 0 {
        (frac, -1074)
    } else {
        (frac | (1u64 << 52), exp_bits - 1075)
    };
    let a = u128::from(m) * 5u128.pow(p as u32);
    let s = e + p as i32;
    let n: u128 = if s >= 0 {
        if s >= 64 || a.leading_zeros() < s as u32 + 64 {
            return None;
        }
        a << s
    } else {
        let shift = (-s) as u32;
        if shift >= 128 {
            // Below 2^-35: rounds to zero.
            0
        } else {
            let q = a >> shift;
            let r = a & ((1u128 << shift) - 1);
            let half = 1u128 << (shift - 1);
            if r > half || (r == half && q & 1 == 1) {
                q + 1
            } else {
                q
            }
        }
    };
    u64::try_from(n).ok()
}

/// The decimal digits of `n` with a point before the last `decimals` of them (at least
/// one digit before it) and `sign`, written at the right end of `out`; the start.
fn digits_from_right(mut n: u64, decimals: usize, negative: bool, out: &mut [u8; 48]) -> usize {
    let mut pos = out.len();
    for _ in 0..decimals {
        pos -= 1;
        out[pos] = b'0' + (n % 10) as u8;
        n /= 10;
    }
    if decimals > 0 {
        pos -= 1;
        out[pos] = b'.';
    }
    loop {
        pos -= 1;
        out[pos] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    if negative {
        pos -= 1;
        out[pos] = b'-';
    }
    pos
}

/// `v` with `p` decimals, as `format!("{v:.p$}")` writes it (the exact binary value
/// rounded half to even, the sign of negative values and of negative zero kept), into
/// `out`; its length, or `None` where the fast path does not apply (non-finite values,
/// more than 17 decimals, or `|v| 10^p` from 2^64 up): then the caller formats.
fn fixed_fast(v: f64, p: usize, out: &mut [u8; 48]) -> Option<usize> {
    let n = scaled_integer(v, p)?;
    let pos = digits_from_right(n, p, v.is_sign_negative(), out);
    let len = out.len() - pos;
    out.copy_within(pos.., 0);
    Some(len)
}

/// `v` as [`general`] writes it (C's `%.{p}g`), into `out`; its length, or `None` where
/// the fast path does not apply (non-finite values; more than 17 significant digits;
/// scientific values from `10^p` up or with more than 17 decimals of their digits, i.e.
/// below about `10^(p-18)`): then the caller formats.
///
/// The `p` digits are `n = |v| 10^d` rounded exactly ([`scaled_integer`]) with `d = p - 1
/// - X`, where `X` is the decimal exponent of `v` rounded to `p` digits: estimated from
/// `log10` and corrected until `10^(p-1) <= n < 10^p`, and where `n = 10^(p-1)` one
/// lower if the digits there stay below `10^p` (a value just below `10^X` rounded up).
fn general_fast(v: f64, p: usize, out: &mut [u8; 48]) -> Option<usize> {
    if !v.is_finite() || !(1..=17).contains(&p) {
        return None;
    }
    let negative = v.is_sign_negative();
    if v == 0.0 {
        let text: &[u8] = if negative { b"-0" } else { b"0" };
        out[..text.len()].copy_from_slice(text);
        return Some(text.len());
    }
    let (low, high) = (10u64.pow(p as u32 - 1), 10u64.pow(p as u32));
    let mut x = v.abs().log10().floor() as i32;
    let mut n = 0;
    for _ in 0..4 {
        let d = usize::try_from(p as i32 - 1 - x).ok()?;
        n = scaled_integer(v, d)?;
        if n >= high {
            x += 1;
        } else if n < low {
            x -= 1;
        } else {
            if n == low {
                // Rounding may have lifted a value below 10^X to it: then its p digits
                // one exponent down stay below 10^p.
                let below = scaled_integer(v, d + 1)?;
                if below < high {
                    x -= 1;
                    n = below;
                }
            }
            break;
        }
    }
    if !(low..high).contains(&n) {
        return None;
    }
    // Trailing zeros of the digits are dropped in both styles.
    let mut decimals = p - 1;
    while decimals > 0 && n % 10 == 0 {
        n /= 10;
        decimals -= 1;
    }
    if x < -4 || x >= p as i32 {
        let mut pos = digits_from_right(n, decimals, negative, out);
        let mut len = out.len() - pos;
        out.copy_within(pos.., 0);
        out[len] = b'e';
        out[len + 1] = if x < 0 { b'-' } else { b'+' };
        len += 2;
        let e = x.unsigned_abs();
        pos = digits_from_right(u64::from(e), 0, false, out);
        let digits = out.len() - pos;
        if digits < 2 {
            out[len] = b'0';
            len += 1;
        }
        out.copy_within(pos.., len);
        Some(len + digits)
    } else {
        // Fixed: the digits with X + 1 of them before the point (X >= 0), or after
        // -X - 1 zeros behind it (X < 0).
        let after = decimals as i32 - x;
        let pos = if after > 0 {
            digits_from_right(n, after as usize, negative, out)
        } else {
            digits_from_right(n * 10u64.pow((-after) as u32), 0, negative, out)
        };
        let len = out.len() - pos;
        out.copy_within(pos.., 0);
        Some(len)
    }
}

/// Writes a row-major table, one row per line, fields separated by `delimiter`, after the
/// `header` lines (written as given, each ended by a line end); [`Format::Label`] columns
/// hold indices into `labels`.
///
/// # Errors
/// The I/O error, or a label index outside `labels`, as text.
pub fn write_table(
    path: &Path,
    values: &[f64],
    formats: &[Format],
    delimiter: char,
    header: Option<&str>,
    labels: &[String],
) -> Result<(), String> {
    let file = File::create(path).map_err(|e| e.to_string())?;
    let mut w = BufWriter::with_capacity(1 << 20, file);
    if let Some(h) = header {
        for line in h.lines() {
            writeln!(w, "{line}").map_err(|e| e.to_string())?;
        }
    }
    let cols = formats.len().max(1);
    let mut digits = [0u8; 48];
    for (r, row) in values.chunks_exact(cols).enumerate() {
        for (k, (v, f)) in row.iter().zip(formats).enumerate() {
            if k > 0 {
                write!(w, "{delimiter}").map_err(|e| e.to_string())?;
            }
            match f {
                Format::Fixed(p) => match fixed_fast(*v, *p, &mut digits) {
                    Some(len) => w.write_all(&digits[..len]),
                    None => write!(w, "{v:.p$}"),
                },
                Format::Exp(p) => write!(w, "{v:.p$e}"),
                Format::General(p) => match general_fast(*v, *p, &mut digits) {
                    Some(len) => w.write_all(&digits[..len]),
                    None => w.write_all(general(*v, *p).as_bytes()),
                },
                Format::Label => {
                    let label = (v.fract() == 0.0 && *v >= 0.0)
                        .then(|| labels.get(*v as usize))
                        .flatten()
                        .ok_or_else(|| format!("row {r}, column {}: no label {v}", k + 1))?;
                    w.write_all(label.as_bytes())
                }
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

    #[test]
    fn general_format_is_cs() {
        // Expected strings as C's printf("%.6g") / Python's f"{v:.6g}" give them.
        for (v, p, want) in [
            (0.0, 6, "0"),
            (-0.0, 6, "-0"),
            (1.0, 6, "1"),
            (123456.0, 6, "123456"),
            (1234567.0, 6, "1.23457e+06"),
            (0.0001, 6, "0.0001"),
            (0.00001234, 6, "1.234e-05"),
            (-2.5e-12, 6, "-2.5e-12"),
            (9.9999996, 6, "10"),
            (999999.6, 6, "1e+06"),
            (0.1 + 0.2, 6, "0.3"),
            (1.5e300, 3, "1.5e+300"),
            (f64::NAN, 6, "nan"),
            (f64::NEG_INFINITY, 6, "-inf"),
            (42.0, 1, "4e+01"),
        ] {
            assert_eq!(general(v, p), want, "{v} with {p} digits");
        }
    }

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
        calendar: false,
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
            table("1 2\n3\n4 5\n", &WS).err().unwrap(),
            (2, "expected 2 fields, found 1".into())
        );
        assert_eq!(table("1 2\nx y\n3 4\n", &WS).err().unwrap().0, 2);
        assert!(table("1 nan\n", &WS).err().unwrap().1.contains("non-finite"));
        assert!(table("1 inf\n", &WS).err().unwrap().1.contains("non-finite"));
        // Two damaged lines: the second is named.
        assert_eq!(table("1 2 3\n4 5\n6\n7 8\n", &WS).err().unwrap().0, 3);
        assert_eq!(table("# only\n", &WS).err().unwrap(), (0, "no data lines".into()));
        assert_eq!(table("", &WS).err().unwrap().1, "no data lines");
        let four = Layout { columns: Some(4), ..WS };
        assert_eq!(table("1 2 3\n", &four).err().unwrap().0, 1);
    }

    #[test]
    fn calendar_stamps_become_days_seconds_and_microseconds() {
        // Days since 1980-01-06 as Python's datetime.date subtraction gives them.
        for (date, days) in [
            ("1980/01/06", 0),
            ("1980/01/05", -1),
            ("2000/02/29", 7359),
            ("2025/07/08", 16620),
            ("2026/1/8", 16804),
            ("2100/03/01", 43884),
        ] {
            assert_eq!(days_since_gps_epoch(date), Some(days), "{date}");
        }
        for bad in [
            "2025/02/29",
            "2100/02/29",
            "2025/13/01",
            "2025/00/10",
            "2025/07/32",
            "25/07/08",
            "2025-07-08",
            "2025/07/08/1",
            "",
        ] {
            assert_eq!(days_since_gps_epoch(bad), None, "{bad}");
        }
        assert_eq!(time_of_day("00:00:03.2"), Some((3, 200_000)));
        assert_eq!(time_of_day("23:59:59.1234567"), Some((86_399, 123_456)));
        assert_eq!(time_of_day("12:34:56.000001"), Some((45_296, 1)));
        for bad in [
            "12:34:56",
            "12:34:56.",
            "24:00:00.0",
            "12:60:00.0",
            "12:00:60.0",
            "1:00:00.00",
            "12:34:5x.0",
            "12-34-56.0",
        ] {
            assert_eq!(time_of_day(bad), None, "{bad}");
        }
        let pos = Layout {
            calendar: true,
            comments: b"%",
            ..WS
        };
        let t = table(
            "% header\n2025/07/08 19:34:12.250 40.1 -105.2\n2025/07/08 19:34:12.500 40.1 -105.2\n",
            &pos,
        )
        .unwrap();
        assert_eq!(t.columns, 5);
        assert_eq!(t.values[..5], [16620.0, 70452.0, 250_000.0, 40.1, -105.2]);
        assert_eq!(t.lines, vec![2, 3]);
        let e = table(
            "2025/07/08 19:34:12.250 1\n2025/07/08 19:34:12.500 1\n2025/07/08 19:34 1\n2025/07/08 19:34:13.0 1\n",
            &pos,
        );
        assert_eq!(
            e.err().unwrap(),
            (3, "not a time (hh:mm:ss.f) in field 2: \"19:34\"".to_string())
        );
    }

    #[test]
    fn partial_first_and_last_records_are_left_out() {
        // A logger started mid-record (half a line) and stopped mid-record (no line end).
        let t = table("3.5 6\n1 2 3\n4 5 6\n7 8", &WS).unwrap();
        assert_eq!((t.values, t.lines), (vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0], vec![2, 3]));
        assert_eq!(t.dropped.len(), 2);
        assert_eq!(t.dropped[0].0, 1);
        assert!(t.dropped[0]
            .1
            .contains("partial first record (expected 3 fields, found 2)"));
        assert_eq!(t.dropped[1].0, 4);
        assert!(t.dropped[1]
            .1
            .contains("partial last record (expected 3 fields, found 2)"));
        // Cut inside a number: "-" or "1e" does not parse; trailing blanks and comments.
        let t = table("e-3 4\n1 2\n3 4\n5 1e\n\n# end\n", &WS).unwrap();
        assert_eq!(t.lines, vec![2, 3]);
        assert_eq!(t.dropped.iter().map(|d| d.0).collect::<Vec<_>>(), vec![1, 4]);
        // A whole last line without its line end is kept.
        let t = table("1 2\n3 4", &WS).unwrap();
        assert_eq!((t.lines, t.dropped.len()), (vec![1, 2], 0));
        // With the field count given, a first line that lacks fields is partial.
        let four = Layout { columns: Some(2), ..WS };
        let t = table("2\n1 2\n3 4\n", &four).unwrap();
        assert_eq!((t.lines, t.dropped[0].0), (vec![2, 3], 1));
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
        write_table(&p, &v, &f, ' ', None, &[]).unwrap();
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
        assert_eq!(Format::parse("g0"), None);
        // Labels by index; an index without a label is refused with its row and column.
        let labels = ["a".to_string(), "bc".to_string()];
        let f = [Format::Label, Format::General(3)];
        write_table(&p, &[1.0, 0.5, 0.0, 1234.0], &f, ',', Some("k,v"), &labels).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "k,v\nbc,0.5\na,1.23e+03\n");
        let e = write_table(&p, &[2.0, 0.0], &f, ',', None, &labels).unwrap_err();
        assert!(e.contains("row 0, column 1"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// 300 000 values of random sign and digits over `decades` decades either side of 1
    /// with a random precision from `p_min` to 17, and as many random bit patterns with
    /// one from `p_min` to 12, each given to `check`.
    fn random_cases(seed: u64, decades: i32, p_min: usize, check: &mut impl FnMut(f64, usize)) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        for _ in 0..300_000 {
            let v = rng.random_range(-1.0..1.0) * 10f64.powi(rng.random_range(-decades..decades));
            check(v, rng.random_range(p_min..=17));
            check(f64::from_bits(rng.random::<u64>()), rng.random_range(p_min..=12));
        }
    }

    /// A fast path checked against its reference: [`Agreement::check`] asserts the same
    /// text wherever the fast path applies and counts those values in `taken`.
    struct Agreement {
        fast: fn(f64, usize, &mut [u8; 48]) -> Option<usize>,
        reference: fn(f64, usize) -> String,
        out: [u8; 48],
        taken: usize,
    }

    impl Agreement {
        fn new(fast: fn(f64, usize, &mut [u8; 48]) -> Option<usize>, reference: fn(f64, usize) -> String) -> Self {
            Self {
                fast,
                reference,
                out: [0u8; 48],
                taken: 0,
            }
        }

        fn check(&mut self, v: f64, p: usize) {
            if let Some(len) = (self.fast)(v, p, &mut self.out) {
                assert_eq!(
                    std::str::from_utf8(&self.out[..len]).unwrap(),
                    (self.reference)(v, p),
                    "{v:e} with {p}"
                );
                self.taken += 1;
            }
        }
    }

    #[test]
    fn fixed_fast_path_writes_what_format_writes() {
        let mut out = [0u8; 48];
        let mut agreement = Agreement::new(fixed_fast, |v, p| format!("{v:.p$}"));
        let mut check = |v: f64, p: usize| agreement.check(v, p);
        // Halves of the last decimal at every precision (over 10^p: next to ties; over
        // 2^p: exact ties in binary), signed zeros, tiny and large values, and values over
        // 40 decades.
        for p in 0..=17 {
            for k in 0..200 {
                check((k as f64 + 0.5) / 10f64.powi(p as i32), p);
                check(-(k as f64 + 0.5) / 2f64.powi(p as i32), p);
                check(k as f64 * 0.125, p);
            }
            for v in [
                0.0, -0.0, 5e-324, -1e-300, 1e-5, 0.5, 1.5, 2.5, -2.5, 9.9999999, 1e15, 1.8e19, 3e30,
            ] {
                check(v, p);
            }
        }
        random_cases(7, 20, 0, &mut check);
        assert!(agreement.taken > 350_000, "{}", agreement.taken);
        assert_eq!(fixed_fast(f64::NAN, 3, &mut out), None);
        assert_eq!(fixed_fast(1e300, 3, &mut out), None);
    }

    #[test]
    fn general_fast_path_writes_what_general_writes() {
        let mut out = [0u8; 48];
        let mut agreement = Agreement::new(general_fast, general);
        let mut check = |v: f64, p: usize| agreement.check(v, p);
        for p in 1..=17 {
            // Where the exponent changes by rounding (9.99.. up to 10^X), halves of the
            // last digit (near ties in decimal, exact ties in binary), the switch to the
            // scientific style at 1e-4 and 10^p, signed zeros.
            for x in -8..=18 {
                let ten = 10f64.powi(x);
                for k in 1..=40 {
                    let below = 1.0 - 0.5 * 10f64.powi(-(p as i32)) * (1.0 + (k as f64 - 20.0) * 1e-3);
                    check(ten * below, p);
                    check(-ten * (1.0 + (k as f64 + 0.5) * 10f64.powi(-(p as i32))), p);
                    check((k as f64 + 0.5) * ten / 2f64.powi(p as i32), p);
                }
            }
            for v in [
                0.0, -0.0, 5e-324, 1e-300, 1e-5, 1e-4, 0.5, 1.5, 2.5, 100.0, 1e15, 1.8e19,
            ] {
                check(v, p);
            }
        }
        random_cases(11, 12, 1, &mut check);
        assert!(agreement.taken > 200_000, "{}", agreement.taken);
        // The innovation tables' values (6 digits, 1e-4 .. 1e5) all take the fast path.
        for k in 0..10_000 {
            let v = (k as f64 * 0.7317).sin() * 10f64.powi(k % 10 - 4);
            assert!(general_fast(v, 6, &mut out).is_some(), "{v:e}");
        }
        for (v, p) in [(f64::NAN, 6), (1234567.0, 6), (1e-30, 6), (1.0, 18)] {
            assert_eq!(general_fast(v, p, &mut out), None, "{v} g{p}");
        }
    }
}
