//! Reader for the Siconos LCP `.dat` format: `n`; storage type (0 = dense); rows, cols;
//! rows, cols again; the n × n matrix in **column-major** order; the n entries of q; then free
//! text. Errors name the file, the line and the field.

use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::problem::Lcp;

/// A `.dat` file that cannot be read.
#[derive(Debug, Error)]
pub enum DatError {
    /// The file cannot be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A field is missing or malformed.
    #[error("{path}:{line}: {field}: expected {expected}, found {found}")]
    Field {
        /// The file.
        path: PathBuf,
        /// 1-based line (of the offending token, or the last line at end of file).
        line: usize,
        /// The field (`n`, `storage type`, `rows`, `M[i][j]`, `q[i]`).
        field: String,
        /// What was expected.
        expected: String,
        /// What was there.
        found: String,
    },
}

/// Largest n accepted: a dense 20 000² matrix is 3.2 GB; beyond that is a malformed header.
pub const MAX_DAT_N: usize = 20_000;

/// Reads a `.dat` file.
pub fn read_dat(path: &Path) -> Result<Lcp, DatError> {
    let text = std::fs::read_to_string(path).map_err(|source| DatError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_dat(&text, path)
}

/// Tokens with their line numbers, and the errors that name them.
struct Tokens<'a, I: Iterator<Item = (usize, &'a str)>> {
    iter: I,
    path: &'a Path,
    last_line: usize,
}

impl<'a, I: Iterator<Item = (usize, &'a str)>> Tokens<'a, I> {
    fn fail(&self, line: usize, field: &str, expected: &str, found: &str) -> DatError {
        DatError::Field {
            path: self.path.to_path_buf(),
            line,
            field: field.to_string(),
            expected: expected.to_string(),
            found: found.to_string(),
        }
    }

    fn next(&mut self, field: &str, expected: &str) -> Result<(usize, &'a str), DatError> {
        match self.iter.next() {
            Some(t) => Ok(t),
            None => Err(self.fail(self.last_line, field, expected, "end of file")),
        }
    }

    fn count(&mut self, field: &str) -> Result<(usize, usize), DatError> {
        let (line, t) = self.next(field, "a positive integer")?;
        match t.parse::<usize>() {
            Ok(v) if v > 0 && v <= MAX_DAT_N => Ok((line, v)),
            Ok(v) => Err(self.fail(line, field, &format!("1..={MAX_DAT_N}"), &v.to_string())),
            Err(_) => Err(self.fail(line, field, "a positive integer", t)),
        }
    }

    fn number(&mut self, field: &str) -> Result<f64, DatError> {
        let (line, t) = self.next(field, "a number")?;
        number(t).ok_or_else(|| self.fail(line, field, "a finite number", t))
    }
}

/// Parses `.dat` text (`path` names it in errors).
pub fn parse_dat(text: &str, path: &Path) -> Result<Lcp, DatError> {
    let mut tokens = Tokens {
        iter: text
            .lines()
            .enumerate()
            .flat_map(|(i, line)| line.split_whitespace().map(move |t| (i + 1, t))),
        path,
        last_line: text.lines().count().max(1),
    };
    let (_, n) = tokens.count("n")?;
    let (line, storage) = tokens.next("storage type", "0 (dense)")?;
    if storage != "0" {
        return Err(tokens.fail(line, "storage type", "0 (dense)", storage));
    }
    for field in ["rows", "cols", "rows (repeated)", "cols (repeated)"] {
        let (line, v) = tokens.count(field)?;
        if v != n {
            return Err(tokens.fail(line, field, &format!("{n} (= n)"), &v.to_string()));
        }
    }
    let mut m = vec![0.0; n * n];
    for col in 0..n {
        for row in 0..n {
            m[row * n + col] = tokens.number(&format!("M[{row}][{col}]"))?;
        }
    }
    let mut q = vec![0.0; n];
    for (i, qi) in q.iter_mut().enumerate() {
        *qi = tokens.number(&format!("q[{i}]"))?;
    }
    Ok(Lcp { n, m, q })
}

fn number(t: &str) -> Option<f64> {
    t.parse::<f64>().ok().filter(|v| v.is_finite())
}

/// Writes an LCP in the `.dat` format [`read_dat`] reads (column-major M, then q), with
/// round-trip exact floats.
pub fn write_dat(
    path: &Path,
    n: usize,
    m: &[f64],
    q: &[f64],
    comment: &str,
) -> std::io::Result<()> {
    use std::fmt::Write as _;
    let mut out = String::new();
    let _ = writeln!(out, "{n}\n0\n{n}\n{n}\n{n}\t{n}");
    for col in 0..n {
        let line: Vec<String> = (0..n)
            .map(|row| format!("{:e}", m[row * n + col]))
            .collect();
        let _ = writeln!(out, "{}", line.join(" "));
    }
    let line: Vec<String> = q.iter().map(|v| format!("{v:e}")).collect();
    let _ = writeln!(out, "{}\n\n{comment}", line.join(" "));
    std::fs::write(path, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Lcp, DatError> {
        parse_dat(text, Path::new("t.dat"))
    }

    #[test]
    fn column_major_matrix_then_q() {
        let lcp = parse("2\n0\n2\n2\n2\t2\n1 3\n2 4\n-1 -2\ncomment 5 6\n").unwrap();
        assert_eq!(lcp.m, vec![1.0, 2.0, 3.0, 4.0]);
        assert_eq!(lcp.q, vec![-1.0, -2.0]);
    }

    #[test]
    fn errors_name_line_and_field() {
        let e = parse("2\n0\n2\n2\n2\t2\n1 3\n2 x\n-1 -2\n")
            .unwrap_err()
            .to_string();
        assert_eq!(e, "t.dat:7: M[1][1]: expected a finite number, found x");
        let e = parse("2\n1\n").unwrap_err().to_string();
        assert!(e.contains("storage type"), "{e}");
        let e = parse("2\n0\n2\n3\n").unwrap_err().to_string();
        assert!(e.contains("cols: expected 2 (= n), found 3"), "{e}");
        let e = parse("2\n0\n2\n2\n2 2\n1 2 3 4\n1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("q[1]") && e.contains("end of file"), "{e}");
        let e = parse("1000000000\n").unwrap_err().to_string();
        assert!(e.contains("n: expected 1..=20000"), "{e}");
        let e = parse("").unwrap_err().to_string();
        assert!(e.contains("n:") && e.contains("end of file"), "{e}");
        let e = parse("2\n0\n2\n2\n2 2\n1 2 3 nan\n1 1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("M[1][1]"), "{e}");
    }
}
