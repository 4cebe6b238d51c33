//! LCS problem files (JSON) for `knead c3 solve`:
//!
//! `A, B, D, d, E, F, H, c` (matrices as arrays of rows, vectors as arrays; or a list of N of
//! them for a time-varying LCS), `N`, `dt`, `Q`, `R` (matrices or diagonals), `QN` (matrix,
//! diagonal or `"dare"`), `G`, `U` (diagonals over [x; λ; u; η]), `x0`, optional `x_des`,
//! `bounds` (`u_min`, `u_max`, `x_min`, `x_max`), `options` (`admm_iter`, `rho_scale`,
//! `projection`: `"c3plus"` | `"miqp"`, `qp`: `"riccati"` | `"clarabel"`, `warm_start`,
//! `scale_lcs`, default true as in the reference). Errors name the file, the key and the
//! expected shape.

use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, DVector};
use serde_json::Value;

use crate::c3plus::C3Settings;
use crate::dare::dare;
use crate::lcs::{Lcs, Stage};
use crate::qp::{Bounds, Cost};

/// A problem file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ProblemFileError {
    /// The file cannot be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// Not JSON.
    #[error("{path}:{line}:{column}: {message}")]
    Json {
        /// The file.
        path: PathBuf,
        /// Line.
        line: usize,
        /// Column.
        column: usize,
        /// Parser message.
        message: String,
    },
    /// A key is missing, unknown, of the wrong type or shape, or out of range.
    #[error("{path}: {key}: {message}")]
    Key {
        /// The file.
        path: PathBuf,
        /// The key.
        key: String,
        /// What was expected.
        message: String,
    },
}

/// Which projection the problem asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Projection {
    /// C3+'s closed-form per-pair projection.
    C3Plus,
    /// Original C3's mixed-integer projection.
    Miqp,
}

/// Which QP path the problem asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum QpPath {
    /// Structured Riccati recursion.
    #[default]
    Riccati,
    /// clarabel.
    Clarabel,
}

/// A loaded problem.
#[derive(Debug, Clone)]
pub struct Problem {
    /// The system.
    pub lcs: Lcs,
    /// The cost.
    pub cost: Cost,
    /// G diagonal over [x; λ; u; η].
    pub g: DVector<f64>,
    /// U diagonal over [x; λ; u; η].
    pub u_weight: DVector<f64>,
    /// Initial state.
    pub x0: DVector<f64>,
    /// Bounds.
    pub bounds: Bounds,
    /// ADMM settings.
    pub settings: C3Settings,
    /// Projection asked for.
    pub projection: Projection,
    /// QP path asked for.
    pub qp: QpPath,
    /// Scale λ by ‖A‖_F/‖D‖_F.
    pub scale_lcs: bool,
}

const KEYS: [&str; 19] = [
    "A", "B", "D", "d", "E", "F", "H", "c", "N", "dt", "Q", "R", "QN", "G", "U", "x0", "x_des",
    "bounds", "options",
];

struct Reader<'a> {
    path: &'a Path,
    root: &'a serde_json::Map<String, Value>,
}

impl Reader<'_> {
    fn err(&self, key: &str, message: impl Into<String>) -> ProblemFileError {
        ProblemFileError::Key {
            path: self.path.to_path_buf(),
            key: key.to_string(),
            message: message.into(),
        }
    }

    fn get(&self, key: &str) -> Result<&Value, ProblemFileError> {
        self.root.get(key).ok_or_else(|| self.err(key, "missing"))
    }

    fn number(&self, key: &str, v: &Value) -> Result<f64, ProblemFileError> {
        v.as_f64()
            .filter(|x| x.is_finite())
            .ok_or_else(|| self.err(key, format!("expected a finite number, got {v}")))
    }

    fn vector(
        &self,
        key: &str,
        v: &Value,
        len: Option<usize>,
    ) -> Result<DVector<f64>, ProblemFileError> {
        let arr = v.as_array().ok_or_else(|| {
            self.err(
                key,
                format!("expected an array of numbers, got {}", kind(v)),
            )
        })?;
        if let Some(len) = len
            && arr.len() != len
        {
            return Err(self.err(key, format!("expected {len} entries, got {}", arr.len())));
        }
        let vals: Result<Vec<f64>, _> = arr
            .iter()
            .enumerate()
            .map(|(i, x)| self.number(&format!("{key}[{i}]"), x))
            .collect();
        Ok(DVector::from_vec(vals?))
    }

    fn matrix(
        &self,
        key: &str,
        v: &Value,
        rows: Option<usize>,
        cols: Option<usize>,
    ) -> Result<DMatrix<f64>, ProblemFileError> {
        let arr = v
            .as_array()
            .ok_or_else(|| self.err(key, format!("expected an array of rows, got {}", kind(v))))?;
        if let Some(r) = rows
            && arr.len() != r
        {
            return Err(self.err(key, format!("expected {r} rows, got {}", arr.len())));
        }
        let mut data = Vec::new();
        let mut width = cols;
        for (i, row) in arr.iter().enumerate() {
            let row = self.vector(&format!("{key}[{i}]"), row, width)?;
            width = Some(row.len());
            data.extend(row.iter());
        }
        let c = width.unwrap_or(0);
        Ok(DMatrix::from_row_slice(arr.len(), c, &data))
    }

    /// One value for every stage: either `parse` of the whole value (repeated), or, when
    /// `time_varying` says the value is a list of per-stage values, one per stage.
    fn per_stage<T: Clone>(
        &self,
        key: &str,
        n_stages: usize,
        what: &str,
        time_varying: impl Fn(&Value) -> bool,
        parse: impl Fn(&str, &Value) -> Result<T, ProblemFileError>,
    ) -> Result<Vec<T>, ProblemFileError> {
        let v = self.get(key)?;
        if !time_varying(v) {
            return Ok(vec![parse(key, v)?; n_stages]);
        }
        let list = v.as_array().expect("time-varying values are arrays");
        if list.len() != n_stages {
            return Err(self.err(
                key,
                format!(
                    "a time-varying {key} needs N = {n_stages} {what}, got {}",
                    list.len()
                ),
            ));
        }
        list.iter()
            .enumerate()
            .map(|(k, x)| parse(&format!("{key}[{k}]"), x))
            .collect()
    }

    /// A matrix, or a list of `n_stages` matrices (time varying).
    fn stages_of_matrix(
        &self,
        key: &str,
        n_stages: usize,
        rows: Option<usize>,
        cols: Option<usize>,
    ) -> Result<Vec<DMatrix<f64>>, ProblemFileError> {
        let nested = |v: &Value| {
            v.as_array()
                .and_then(|a| a.first())
                .and_then(|r| r.as_array())
                .and_then(|r| r.first())
                .is_some_and(|x| x.is_array())
        };
        self.per_stage(key, n_stages, "matrices", nested, |k, m| {
            self.matrix(k, m, rows, cols)
        })
    }

    /// A vector, or a list of `n_stages` vectors (time varying).
    fn stages_of_vector(
        &self,
        key: &str,
        n_stages: usize,
        len: usize,
    ) -> Result<Vec<DVector<f64>>, ProblemFileError> {
        let nested = |v: &Value| {
            v.as_array()
                .and_then(|a| a.first())
                .is_some_and(|x| x.is_array())
        };
        self.per_stage(key, n_stages, "vectors", nested, |k, x| {
            self.vector(k, x, Some(len))
        })
    }

    /// A square weight: a matrix or its diagonal.
    fn weight(&self, key: &str, v: &Value, n: usize) -> Result<DMatrix<f64>, ProblemFileError> {
        let m = if v
            .as_array()
            .and_then(|a| a.first())
            .is_some_and(|x| x.is_array())
        {
            self.matrix(key, v, Some(n), Some(n))?
        } else {
            DMatrix::from_diagonal(&self.vector(key, v, Some(n))?)
        };
        if (&m - m.transpose()).amax() > 1e-12 * m.amax().max(1.0) {
            return Err(self.err(key, "expected a symmetric matrix"));
        }
        if m.symmetric_eigenvalues()
            .iter()
            .any(|e| *e < -1e-12 * m.amax().max(1.0))
        {
            return Err(self.err(key, "expected a positive semidefinite weight"));
        }
        Ok(m)
    }
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// Reads and validates a problem file.
pub fn load_problem(path: &Path) -> Result<Problem, ProblemFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| ProblemFileError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_problem(&text, path)
}

/// Parses problem text (`path` names it in errors).
pub fn parse_problem(text: &str, path: &Path) -> Result<Problem, ProblemFileError> {
    let value: Value = serde_json::from_str(text).map_err(|e| ProblemFileError::Json {
        path: path.to_path_buf(),
        line: e.line(),
        column: e.column(),
        message: e.to_string(),
    })?;
    let root = value.as_object().ok_or_else(|| ProblemFileError::Key {
        path: path.to_path_buf(),
        key: "(top level)".into(),
        message: format!("expected an object, got {}", kind(&value)),
    })?;
    let r = Reader { path, root };
    if let Some(unknown) = root.keys().find(|k| !KEYS.contains(&k.as_str())) {
        return Err(r.err(
            unknown,
            format!("unknown key (expected one of {})", KEYS.join(", ")),
        ));
    }
    let n_stages =
        r.get("N")?
            .as_u64()
            .filter(|n| (1..=1000).contains(n))
            .ok_or_else(|| r.err("N", "expected an integer horizon in 1..=1000"))? as usize;
    let dt = r.number("dt", r.get("dt")?)?;
    if dt <= 0.0 {
        return Err(r.err("dt", format!("expected a positive time step, got {dt}")));
    }
    let a = r.stages_of_matrix("A", n_stages, None, None)?;
    let n = a[0].nrows();
    if n == 0 || a[0].ncols() != n {
        return Err(r.err(
            "A",
            format!(
                "expected a square n×n matrix, got {}×{}",
                a[0].nrows(),
                a[0].ncols()
            ),
        ));
    }
    let a = r.stages_of_matrix("A", n_stages, Some(n), Some(n))?;
    let b = r.stages_of_matrix("B", n_stages, Some(n), None)?;
    let k = b[0].ncols();
    let d = r.stages_of_matrix("D", n_stages, Some(n), None)?;
    let m = d[0].ncols();
    let d0 = r.stages_of_vector("d", n_stages, n)?;
    let e = r.stages_of_matrix("E", n_stages, Some(m), Some(n))?;
    let f = r.stages_of_matrix("F", n_stages, Some(m), Some(m))?;
    let h = r.stages_of_matrix("H", n_stages, Some(m), Some(k))?;
    let c = r.stages_of_vector("c", n_stages, m)?;
    let stages = (0..n_stages)
        .map(|i| Stage {
            a: a[i].clone(),
            b: b[i].clone(),
            d: d[i].clone(),
            d0: d0[i].clone(),
            e: e[i].clone(),
            f: f[i].clone(),
            h: h[i].clone(),
            c: c[i].clone(),
        })
        .collect();
    let lcs = Lcs::new(stages, dt).map_err(|e| r.err("A", e.to_string()))?;
    let q = r.weight("Q", r.get("Q")?, n)?;
    let rw = r.weight("R", r.get("R")?, k)?;
    if rw.symmetric_eigenvalues().iter().any(|e| *e <= 0.0) {
        return Err(r.err("R", "expected a positive definite input weight"));
    }
    let qn = match r.get("QN")? {
        Value::String(s) if s == "dare" => dare(&lcs.stages[0].a, &lcs.stages[0].b, &q, &rw)
            .map_err(|e| r.err("QN", e.to_string()))?,
        Value::String(s) => {
            return Err(r.err(
                "QN",
                format!("expected a matrix, a diagonal or \"dare\", got \"{s}\""),
            ));
        }
        v => r.weight("QN", v, n)?,
    };
    let nz = n + 2 * m + k;
    let g = r.vector("G", r.get("G")?, Some(nz))?;
    let u_weight = r.vector("U", r.get("U")?, Some(nz))?;
    for (key, v) in [("G", &g), ("U", &u_weight)] {
        if let Some(i) = v.iter().position(|x| *x < 0.0) {
            return Err(r.err(&format!("{key}[{i}]"), "expected a weight ≥ 0"));
        }
    }
    let x0 = r.vector("x0", r.get("x0")?, Some(n))?;
    let x_des = match root.get("x_des") {
        Some(v) => r.vector("x_des", v, Some(n))?,
        None => DVector::zeros(n),
    };
    let mut bounds = Bounds::default();
    if let Some(bv) = root.get("bounds") {
        let obj = bv
            .as_object()
            .ok_or_else(|| r.err("bounds", format!("expected an object, got {}", kind(bv))))?;
        for (key, v) in obj {
            let field = format!("bounds.{key}");
            match key.as_str() {
                "u_min" => bounds.u_min = Some(r.vector(&field, v, Some(k))?),
                "u_max" => bounds.u_max = Some(r.vector(&field, v, Some(k))?),
                "x_min" => bounds.x_min = Some(r.vector(&field, v, Some(n))?),
                "x_max" => bounds.x_max = Some(r.vector(&field, v, Some(n))?),
                _ => return Err(r.err(&field, "unknown key (expected u_min, u_max, x_min, x_max)")),
            }
        }
        for (lo, hi, name) in [
            (&bounds.u_min, &bounds.u_max, "u"),
            (&bounds.x_min, &bounds.x_max, "x"),
        ] {
            if let (Some(lo), Some(hi)) = (lo, hi)
                && let Some(i) = (0..lo.len()).find(|&i| lo[i] > hi[i])
            {
                return Err(r.err(
                    &format!("bounds.{name}_min[{i}]"),
                    format!("{} exceeds {name}_max {}", lo[i], hi[i]),
                ));
            }
        }
        // A bounded variable is enforced in the projection; with zero G weight that
        // projection never reaches the QP.
        for (present, off, len, name) in [
            (
                bounds.u_min.is_some() || bounds.u_max.is_some(),
                n + m,
                k,
                "u",
            ),
            (bounds.x_min.is_some() || bounds.x_max.is_some(), 0, n, "x"),
        ] {
            if present && let Some(i) = (0..len).find(|&i| g[off + i] <= 0.0) {
                return Err(r.err(
                        &format!("G[{}]", off + i),
                        format!("{name} is bounded, so its G weight must be positive (the projection enforces the bound only through G)"),
                    ));
            }
        }
    }
    let mut settings = C3Settings::default();
    let (mut projection, mut qp, mut scale_lcs) = (Projection::C3Plus, QpPath::Riccati, true);
    if let Some(ov) = root.get("options") {
        let obj = ov
            .as_object()
            .ok_or_else(|| r.err("options", format!("expected an object, got {}", kind(ov))))?;
        for (key, v) in obj {
            let field = format!("options.{key}");
            match key.as_str() {
                "admm_iter" => {
                    settings.admm_iter = v.as_u64().filter(|x| *x <= 1000).ok_or_else(|| r.err(&field, "expected an integer in 0..=1000"))? as usize
                }
                "rho_scale" => {
                    settings.rho_scale = r.number(&field, v)?;
                    if settings.rho_scale < 1.0 {
                        return Err(r.err(&field, "expected a number ≥ 1"));
                    }
                }
                "warm_start" => settings.warm_start = v.as_bool().ok_or_else(|| r.err(&field, "expected true or false"))?,
                "scale_lcs" => scale_lcs = v.as_bool().ok_or_else(|| r.err(&field, "expected true or false"))?,
                "projection" => {
                    projection = match v.as_str() {
                        Some("c3plus") => Projection::C3Plus,
                        Some("miqp") => Projection::Miqp,
                        _ => return Err(r.err(&field, format!("expected \"c3plus\" or \"miqp\", got {v}"))),
                    }
                }
                "qp" => {
                    qp = match v.as_str() {
                        Some("riccati") => QpPath::Riccati,
                        Some("clarabel") => QpPath::Clarabel,
                        _ => return Err(r.err(&field, format!("expected \"riccati\" or \"clarabel\", got {v}"))),
                    }
                }
                _ => return Err(r.err(&field, "unknown key (expected admm_iter, rho_scale, projection, qp, warm_start, scale_lcs)")),
            }
        }
    }
    settings.qp = qp;
    settings.projection = projection;
    settings.scale_lcs = scale_lcs;
    Ok(Problem {
        lcs,
        cost: Cost {
            q,
            r: rw,
            qn,
            x_des,
        },
        g,
        u_weight,
        x0,
        bounds,
        settings,
        projection,
        qp,
        scale_lcs,
    })
}
