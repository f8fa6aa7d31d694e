//! Numeric columns of a CSV file (docs/theory.md, "Files"), in one pass (two halves at once
//! for a large file): the lines split at the delimiter (or at runs of white space), the
//! numbers by the correctly rounded fast_float algorithm (the `fast-float2` crate), so they
//! are bit for bit those of Python's `float()`; the columns go straight into their arrays
//! (memory: the arrays), the line of
//! each row is kept only when rows do not simply follow the header, and a line that is too
//! long or not UTF-8 is named. A row this fast path does not read (a field that is not a
//! number, a missing column, a quoted field: CSV quoting is left to Python's `csv` module)
//! stops it, and the caller reads line by line to name the line and the problem.

use std::fs::File;
use std::io::{BufRead, BufReader, Read};

use crate::error::{Error, Result};

/// Why the fast path stopped.
#[derive(Debug, Clone, PartialEq)]
pub enum Stop {
    /// Line `line` (1-based) is longer than the limit.
    LongLine(u64),
    /// Line `line` is not UTF-8.
    NotUtf8(u64),
    /// Line `line` cannot be read as numbers in the wanted columns.
    Row(u64),
}

/// The columns read, and the line of each row when rows do not follow the header unbroken.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Columns {
    pub columns: Vec<Vec<f64>>,
    pub lines: Option<Vec<u64>>,
}

/// One stretch of a file's lines, parsed: its columns, its last line's number, its rows,
/// and the line of each row when some line of the stretch holds no row.
struct Part {
    columns: Vec<Vec<f64>>,
    lines: Option<Vec<u64>>,
    rows: u64,
    last_line: u64,
}

/// Parses the lines of `input`, the first of which is line `first_line` (1-based). Lines
/// are taken from the reader's buffer where they lie whole in it (copied only when one
/// straddles two fills).
fn parse_part<R: BufRead>(
    mut input: R,
    first_line: u64,
    delimiter: Option<u8>,
    wanted: &[usize],
    max_line: usize,
    expect: usize,
) -> Result<std::result::Result<Part, Stop>> {
    let mut columns: Vec<Vec<f64>> = vec![Vec::with_capacity(expect); wanted.len()];
    let mut explicit: Option<Vec<u64>> = None;
    let mut rows: u64 = 0;
    // the column of each field index, or usize::MAX for a field not wanted
    let top = wanted.iter().copied().max().unwrap_or(0);
    let mut slot = vec![usize::MAX; top + 1];
    for (k, &w) in wanted.iter().enumerate() {
        slot[w] = k;
    }
    let mut values = vec![0.0f64; wanted.len()];
    // one line (without its newline): Ok(true) a row, Ok(false) blank or comment
    let row = |raw: &[u8], line: u64, values: &mut [f64]| -> std::result::Result<bool, Stop> {
        if raw.len() > max_line {
            return Err(Stop::LongLine(line));
        }
        let first = raw.iter().position(|b| !b.is_ascii_whitespace());
        match first {
            None => return Ok(false),                      // blank
            Some(i) if raw[i] == b'#' => return Ok(false), // a comment
            _ => {}
        }
        let body = raw.strip_suffix(b"\r").unwrap_or(raw);
        let mut got = 0usize;
        let mut field = |i: usize, f: &[u8]| -> std::result::Result<bool, Stop> {
            if i > top {
                return Ok(false);
            }
            let k = slot[i];
            if k != usize::MAX {
                // fast_float's correctly rounded conversion, on the bytes (no UTF-8 pass: a byte
                // that is not part of a number fails the parse, and the line-by-line reading
                // then names the line)
                let f = f.trim_ascii();
                values[k] = match fast_float2::parse::<f64, _>(f) {
                    Ok(v) => v,
                    Err(_) => {
                        return Err(if std::str::from_utf8(f).is_err() {
                            Stop::NotUtf8(line)
                        } else {
                            Stop::Row(line)
                        })
                    }
                };
                got += 1;
            }
            Ok(true)
        };
        match delimiter {
            Some(d) => {
                if memchr::memchr(b'"', body).is_some() {
                    return Err(Stop::Row(line)); // quoting: the csv module's job
                }
                // a wanted field is parsed where it starts (the parser finds its end, which
                // must be the delimiter, white space before it aside); an unwanted one is
                // skipped to the next delimiter: one pass over the line
                let mut pos = 0usize;
                for &k in &slot {
                    if k == usize::MAX {
                        match memchr::memchr(d, &body[pos..]) {
                            Some(j) => pos += j + 1,
                            None => break, // the line ends before a wanted field: counted below
                        }
                        continue;
                    }
                    while pos < body.len() && body[pos] != d && body[pos].is_ascii_whitespace() {
                        pos += 1;
                    }
                    let rest = &body[pos..];
                    let (value, used) = match fast_float2::parse_partial::<f64, _>(rest) {
                        Ok(parsed) => parsed,
                        Err(_) => {
                            let end = memchr::memchr(d, rest).unwrap_or(rest.len());
                            return Err(if std::str::from_utf8(&rest[..end]).is_err() {
                                Stop::NotUtf8(line)
                            } else {
                                Stop::Row(line)
                            });
                        }
                    };
                    pos += used;
                    while pos < body.len() && body[pos] != d && body[pos].is_ascii_whitespace() {
                        pos += 1;
                    }
                    if pos < body.len() && body[pos] != d {
                        // more than a number in the field
                        let end = memchr::memchr(d, &body[pos..]).map_or(body.len(), |j| pos + j);
                        return Err(if std::str::from_utf8(&body[pos..end]).is_err() {
                            Stop::NotUtf8(line)
                        } else {
                            Stop::Row(line)
                        });
                    }
                    values[k] = value;
                    got += 1;
                    if pos >= body.len() {
                        break;
                    }
                    pos += 1; // the delimiter
                }
            }
            None => {
                for (i, f) in body
                    .split(|b| b.is_ascii_whitespace())
                    .filter(|f| !f.is_empty())
                    .enumerate()
                {
                    if !field(i, f)? {
                        break;
                    }
                }
            }
        }
        if got != wanted.len() {
            return Err(Stop::Row(line));
        }
        Ok(true)
    };
    let mut line = first_line - 1;
    let mut pending: Vec<u8> = Vec::new(); // a line cut by the end of a fill
    let mut record = |line: u64, columns: &mut Vec<Vec<f64>>, values: &[f64]| {
        for (c, &v) in columns.iter_mut().zip(values) {
            c.push(v);
        }
        if explicit.is_none() && line != first_line + rows {
            explicit = Some((0..rows).map(|r| first_line + r).collect());
        }
        if let Some(lines) = explicit.as_mut() {
            lines.push(line);
        }
        rows += 1;
    };
    loop {
        let buf = input
            .fill_buf()
            .map_err(|e| Error::invalid("path", format!("cannot read the file ({e})")))?;
        if buf.is_empty() {
            break;
        }
        let len = buf.len();
        let mut start = 0usize;
        for nl in memchr::memchr_iter(b'\n', buf) {
            line += 1;
            let ok = if pending.is_empty() {
                row(&buf[start..nl], line, &mut values)
            } else {
                pending.extend_from_slice(&buf[start..nl]);
                let r = row(&pending, line, &mut values);
                pending.clear();
                r
            };
            match ok {
                Ok(true) => record(line, &mut columns, &values),
                Ok(false) => {}
                Err(stop) => return Ok(Err(stop)),
            }
            start = nl + 1;
        }
        if pending.len() <= max_line + 1 {
            pending.extend_from_slice(&buf[start..len.min(start + max_line + 2)]);
        }
        input.consume(len);
    }
    if !pending.is_empty() {
        line += 1;
        match row(&pending, line, &mut values) {
            Ok(true) => record(line, &mut columns, &values),
            Ok(false) => {}
            Err(stop) => return Ok(Err(stop)),
        }
    }
    Ok(Ok(Part {
        columns,
        lines: explicit,
        rows,
        last_line: line,
    }))
}

/// Joins consecutive parts: `a` from line `first_a`, `b`'s lines counted from 1 within it.
fn join(a: Part, first_a: u64, b: Part) -> Part {
    let offset = a.last_line;
    // one unbroken run of rows: each part's lines all rows, none left over at a's end
    let unbroken = a.lines.is_none() && b.lines.is_none() && a.last_line + 1 == first_a + a.rows;
    let lines = if unbroken {
        None
    } else {
        let mut l = a
            .lines
            .unwrap_or_else(|| (0..a.rows).map(|r| first_a + r).collect());
        match b.lines {
            Some(lb) => l.extend(lb.into_iter().map(|v| v + offset)),
            None => l.extend((0..b.rows).map(|r| offset + 1 + r)),
        }
        Some(l)
    };
    let columns = a
        .columns
        .into_iter()
        .zip(b.columns)
        .map(|(mut x, y)| {
            x.reserve_exact(y.len());
            x.extend_from_slice(&y);
            x
        })
        .collect();
    Part {
        columns,
        lines,
        rows: a.rows + b.rows,
        last_line: a.last_line + b.last_line,
    }
}

/// Reads columns `wanted` (0-based) of every data row after line `header_line` (1-based) of
/// `reader`: `delimiter` a byte, or None for runs of white space; `#` lines and blank lines
/// are skipped; `expect` rows are reserved up front. `Ok(Err(stop))` where the fast path
/// cannot go on.
pub fn read_columns<R: Read>(
    reader: R,
    header_line: u64,
    delimiter: Option<u8>,
    wanted: &[usize],
    max_line: usize,
    expect: usize,
) -> Result<std::result::Result<Columns, Stop>> {
    let mut input = BufReader::with_capacity(1 << 20, reader);
    skip_lines(&mut input, header_line)?;
    Ok(parse_part(input, header_line + 1, delimiter, wanted, max_line, expect)?.map(finish))
}

fn finish(part: Part) -> Columns {
    let mut columns = part.columns;
    // the arrays hold what they need and no more (the estimate may have been generous)
    for c in columns.iter_mut() {
        c.shrink_to_fit();
    }
    Columns {
        columns,
        lines: part.lines,
    }
}

/// Reads past `count` lines; the bytes read.
fn skip_lines<R: BufRead>(input: &mut R, count: u64) -> Result<u64> {
    let (mut skip, mut bytes) = (Vec::new(), 0u64);
    for _ in 0..count {
        skip.clear();
        let k = input
            .read_until(b'\n', &mut skip)
            .map_err(|e| Error::invalid("path", format!("cannot read the file ({e})")))?;
        if k == 0 {
            break;
        }
        bytes += k as u64;
    }
    Ok(bytes)
}

/// Files of at least this many bytes are read in two halves at once.
const SPLIT_BYTES: u64 = 8 << 20;

/// `read_columns` of the file at `path`; a large file in two halves in parallel, split at
/// a line start near its middle, the second half's lines numbered on from the first's.
pub fn read_file_columns(
    path: &str,
    header_line: u64,
    delimiter: Option<u8>,
    wanted: &[usize],
    max_line: usize,
) -> Result<std::result::Result<Columns, Stop>> {
    use std::io::{Seek, SeekFrom};

    let open = || {
        File::open(path).map_err(|e| Error::invalid("path", format!("{path}: cannot open ({e})")))
    };
    let mut file = open()?;
    let size = file.metadata().map_or(0, |m| m.len());
    // the rows expected from the file's size and the length of its first lines (so that the
    // arrays are not regrown: each regrowth holds two copies for a moment)
    let mut head = vec![0u8; 1 << 16];
    let got = file.read(&mut head).unwrap_or(0);
    let per_line = (got / memchr::memchr_iter(b'\n', &head[..got]).count().max(1)).max(1);
    let expect = (size as usize / per_line) * 21 / 20 + 16;
    let mut input = BufReader::with_capacity(1 << 20, open()?);
    let start = skip_lines(&mut input, header_line)?;
    if size < SPLIT_BYTES {
        return Ok(
            parse_part(input, header_line + 1, delimiter, wanted, max_line, expect)?.map(finish),
        );
    }
    // the second half starts after the first newline past the middle
    let mut probe = BufReader::new(open()?);
    let middle = start + (size - start) / 2;
    probe
        .seek(SeekFrom::Start(middle))
        .map_err(|e| Error::invalid("path", format!("cannot read the file ({e})")))?;
    let cut = middle + skip_lines(&mut probe, 1)?;
    let first = input.take(cut - start);
    let (a, b) = rayon::join(
        || {
            parse_part(
                first,
                header_line + 1,
                delimiter,
                wanted,
                max_line,
                expect / 2 + 16,
            )
        },
        || parse_part(probe, 1, delimiter, wanted, max_line, expect / 2 + 16),
    );
    let a = match a? {
        Ok(a) => a,
        Err(stop) => return Ok(Err(stop)),
    };
    let b = match b? {
        Ok(b) => b,
        // the second half's line, numbered on from the first half's
        Err(stop) => {
            return Ok(Err(match stop {
                Stop::LongLine(l) => Stop::LongLine(l + a.last_line),
                Stop::NotUtf8(l) => Stop::NotUtf8(l + a.last_line),
                Stop::Row(l) => Stop::Row(l + a.last_line),
            }))
        }
    };
    Ok(Ok(finish(join(a, header_line + 1, b))))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_halves_read_as_one() {
        // the file split at every line start gives what one pass gives
        let text = "tau,dtheta\n1,2\n3,4\n# c\n\n5,6\n7,8\n9,10\n";
        let whole = read_columns(text.as_bytes(), 1, Some(b','), &[0, 1], 99, 0)
            .unwrap()
            .unwrap();
        let body = &text.as_bytes()[11..];
        let mut cut = 0;
        while let Some(i) = body[cut..].iter().position(|&b| b == b'\n') {
            cut += i + 1;
            let a = parse_part(&body[..cut], 2, Some(b','), &[0, 1], 99, 0)
                .unwrap()
                .unwrap();
            let b = parse_part(&body[cut..], 1, Some(b','), &[0, 1], 99, 0)
                .unwrap()
                .unwrap();
            let joined = finish(join(a, 2, b));
            assert_eq!(joined, whole, "cut after byte {cut}");
        }
        let plain = "tau,dtheta\n1,2\n3,4\n5,6\n";
        let a = parse_part(&plain.as_bytes()[11..15], 2, Some(b','), &[0, 1], 99, 0)
            .unwrap()
            .unwrap();
        let b = parse_part(&plain.as_bytes()[15..], 1, Some(b','), &[0, 1], 99, 0)
            .unwrap()
            .unwrap();
        assert_eq!(finish(join(a, 2, b)).lines, None);
    }

    #[test]
    fn columns_lines_and_stops() {
        let text = b"# units: tau=s\ntau,x,dtheta\n1.5,a,2.25\n3,b,4\n\n# note\n5,c,6e-3\n";
        let got = read_columns(&text[..], 2, Some(b','), &[0, 2], 1 << 16, 0)
            .unwrap()
            .unwrap();
        assert_eq!(
            got.columns,
            vec![vec![1.5, 3.0, 5.0], vec![2.25, 4.0, 6e-3]]
        );
        assert_eq!(got.lines, Some(vec![3, 4, 7]));
        let plain = read_columns(
            &b"tau dtheta\n 1  2\n3\t4\n"[..],
            1,
            None,
            &[0, 1],
            1 << 16,
            0,
        )
        .unwrap()
        .unwrap();
        assert_eq!(
            (plain.columns, plain.lines),
            (vec![vec![1.0, 3.0], vec![2.0, 4.0]], None)
        );
        let bad = read_columns(
            &b"tau,dtheta\n1,2\n3,x\n"[..],
            1,
            Some(b','),
            &[0, 1],
            1 << 16,
            0,
        )
        .unwrap();
        assert_eq!(bad, Err(Stop::Row(3)));
        let short = read_columns(
            &b"tau,dtheta\n1,2\n3\n"[..],
            1,
            Some(b','),
            &[0, 1],
            1 << 16,
            0,
        )
        .unwrap();
        assert_eq!(short, Err(Stop::Row(3)));
        let long = read_columns(
            &b"tau,dtheta\n1,2\n333333,4\n"[..],
            1,
            Some(b','),
            &[0, 1],
            5,
            0,
        )
        .unwrap();
        assert_eq!(long, Err(Stop::LongLine(3)));
        // correctly rounded, as Python's float()
        let digits = read_columns(
            &b"a,b\n0.1,17.248748461975083\n"[..],
            1,
            Some(b','),
            &[0, 1],
            99,
            0,
        )
        .unwrap()
        .unwrap();
        assert_eq!(
            digits.columns[1][0].to_bits(),
            17.248748461975083f64.to_bits()
        );
    }
}
