//! Launch files (TOML): which processes, how they start, restart and stop, and the real-time
//! settings each is handed. Unknown keys, wrong types and bad values are errors naming the
//! file, the line (syntax and types) and the field.
//!
//! ```toml
//! [launch]
//! name = "sim"
//! scene = "shared/scenes/flatten.toml"   # {scene} in args; `--scene` overrides
//! calibration = "calibration/camera.toml" # {calibration} in args; `--calibration` overrides
//! run_dir = "runs/{stamp}"               # {run_dir} in args
//! shutdown_timeout = 5.0                  # s per process before SIGKILL
//! ready_timeout = 30.0                    # s for a process's services to appear
//! stop_first = ["bridge"]                 # told first: the robot holds
//! stop_last = ["recorder"]                # told last: the MCAP is finished
//!
//! [[process]]
//! name = "bridge"
//! binary = "knead-bridge"                 # beside `knead`, or a path
//! args = ["--scene", "{scene}"]          # also {run_dir}, {stamp}, {restart} (restart count)
//! env = { RUST_BACKTRACE = "1" }
//! required = true                         # its exit tears the set down
//! restart = "never"                       # or "on-failure"
//! max_restarts = 3                        # within restart_window seconds
//! restart_window = 60.0
//! restart_backoff = 0.5                   # s, doubled per restart
//! after = ["sim"]                         # started once these are ready
//! ready_services = ["robot/command"]      # ready when these services exist
//! rt = { priority = 80, thread = "bridge-loop", cpus = [1], mlockall = true }
//! ```

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::Deserialize;

/// `[launch]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchSection {
    /// Name of the set.
    pub name: String,
    /// Default scene for `{scene}`.
    #[serde(default)]
    pub scene: Option<PathBuf>,
    /// Default camera extrinsics for `{calibration}` (written by `knead calibrate camera`).
    #[serde(default)]
    pub calibration: Option<PathBuf>,
    /// Run folder for `{run_dir}` (may contain `{stamp}`).
    #[serde(default = "d_run_dir")]
    pub run_dir: String,
    /// Seconds per process before SIGKILL.
    #[serde(default = "d_shutdown")]
    pub shutdown_timeout: f64,
    /// Seconds for a process's services to appear.
    #[serde(default = "d_ready")]
    pub ready_timeout: f64,
    /// Stopped first, in this order.
    #[serde(default)]
    pub stop_first: Vec<String>,
    /// Stopped last, in this order.
    #[serde(default)]
    pub stop_last: Vec<String>,
}

fn d_run_dir() -> String {
    "runs/{stamp}".into()
}
fn d_shutdown() -> f64 {
    5.0
}
fn d_ready() -> f64 {
    30.0
}
fn d_restart() -> String {
    "never".into()
}
fn d_max() -> u32 {
    3
}
fn d_window() -> f64 {
    60.0
}
fn d_backoff() -> f64 {
    0.5
}
fn d_true() -> bool {
    true
}

/// A process's real-time settings, handed to it in `KNEAD_RT_*`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RtSpec {
    /// SCHED_FIFO priority of `thread`.
    #[serde(default)]
    pub priority: Option<i32>,
    /// The thread (its name in /proc) the process applies them to and the launcher checks.
    pub thread: String,
    /// CPU affinity.
    #[serde(default)]
    pub cpus: Vec<usize>,
    /// mlockall.
    #[serde(default)]
    pub mlockall: bool,
}

/// One `[[process]]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessSpec {
    /// Unique name.
    pub name: String,
    /// Binary: a workspace binary beside `knead`, or a path.
    pub binary: String,
    /// Arguments (placeholders {scene}, {run_dir}, {stamp}).
    #[serde(default)]
    pub args: Vec<String>,
    /// Extra environment.
    #[serde(default)]
    pub env: BTreeMap<String, String>,
    /// Its exit tears the set down.
    #[serde(default = "d_true")]
    pub required: bool,
    /// "never" or "on-failure".
    #[serde(default = "d_restart")]
    pub restart: String,
    /// Restarts allowed within `restart_window`.
    #[serde(default = "d_max")]
    pub max_restarts: u32,
    /// Seconds.
    #[serde(default = "d_window")]
    pub restart_window: f64,
    /// Seconds before the first restart, doubled after each.
    #[serde(default = "d_backoff")]
    pub restart_backoff: f64,
    /// Started once these processes are ready.
    #[serde(default)]
    pub after: Vec<String>,
    /// Ready when these services (e.g. "robot/state") exist.
    #[serde(default)]
    pub ready_services: Vec<String>,
    /// Real-time settings.
    #[serde(default)]
    pub rt: Option<RtSpec>,
    /// The whole process's CPU affinity, set by the launcher before it starts the binary
    /// (inherited by every thread; systemd's `CPUAffinity=`): for processes that keep off
    /// the real-time CPUs and do not read `KNEAD_RT_*`, such as the Python camera service.
    /// Empty (the default): any CPU.
    #[serde(default)]
    pub cpus: Vec<usize>,
}

/// The largest CPU number a process's `cpus` may name (a `cpu_set_t` holds 1024).
pub const MAX_CPU: usize = 1023;

/// A launch file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchFile {
    /// `[launch]`.
    pub launch: LaunchSection,
    /// `[[process]]`.
    #[serde(default)]
    pub process: Vec<ProcessSpec>,
}

/// A launch file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// Unreadable.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// Syntax, unknown key or wrong type.
    #[error("{path}:{line}: {message}")]
    Syntax {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// The parser's message.
        message: String,
    },
    /// A bad value.
    #[error("{path}: {field}: {message}")]
    Field {
        /// The file.
        path: PathBuf,
        /// Dotted field.
        field: String,
        /// What is wrong.
        message: String,
    },
}

/// Reads and validates a launch file; `resolve` finds binaries (it reports a missing one).
pub fn load(
    path: &Path,
    resolve: impl Fn(&str) -> Option<PathBuf>,
) -> Result<LaunchFile, LaunchError> {
    let text = std::fs::read_to_string(path).map_err(|source| LaunchError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&text, path, resolve)
}

/// Parses and validates launch-file text (`path` names it in errors).
pub fn parse(
    text: &str,
    path: &Path,
    resolve: impl Fn(&str) -> Option<PathBuf>,
) -> Result<LaunchFile, LaunchError> {
    let text = text.to_string();
    let file: LaunchFile = toml::from_str(&text).map_err(|e| {
        let line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1)
            .unwrap_or(1);
        LaunchError::Syntax {
            path: path.to_path_buf(),
            line,
            message: e.message().to_string(),
        }
    })?;
    let field = |field: String, message: String| LaunchError::Field {
        path: path.to_path_buf(),
        field,
        message,
    };
    let l = &file.launch;
    for (name, v) in [
        ("launch.shutdown_timeout", l.shutdown_timeout),
        ("launch.ready_timeout", l.ready_timeout),
    ] {
        if !(v.is_finite() && v > 0.0 && v <= 600.0) {
            return Err(field(name.into(), format!("expected 0 … 600 s, got {v}")));
        }
    }
    if file.process.is_empty() {
        return Err(field(
            "process".into(),
            "expected at least one [[process]]".into(),
        ));
    }
    let mut names = BTreeSet::new();
    for (i, p) in file.process.iter().enumerate() {
        let f = |k: &str| format!("process[{i}].{k}");
        if p.name.is_empty() || !names.insert(p.name.clone()) {
            return Err(field(
                f("name"),
                format!("expected a unique, non-empty name, got `{}`", p.name),
            ));
        }
        if resolve(&p.binary).is_none() {
            return Err(field(
                f("binary"),
                format!("`{}` not found (beside knead, or as a path)", p.binary),
            ));
        }
        if p.restart != "never" && p.restart != "on-failure" {
            return Err(field(
                f("restart"),
                format!("expected \"never\" or \"on-failure\", got `{}`", p.restart),
            ));
        }
        for (k, v) in [
            ("restart_window", p.restart_window),
            ("restart_backoff", p.restart_backoff),
        ] {
            if !(v.is_finite() && (0.0..=3600.0).contains(&v)) {
                return Err(field(f(k), format!("expected 0 … 3600 s, got {v}")));
            }
        }
        if let Some(c) = p.cpus.iter().find(|c| **c > MAX_CPU) {
            return Err(field(
                f("cpus"),
                format!("expected CPU numbers 0 ..= {MAX_CPU}, got {c}"),
            ));
        }
        if let Some(rt) = &p.rt {
            if let Some(prio) = rt.priority
                && !(1..=99).contains(&prio)
            {
                return Err(field(
                    f("rt.priority"),
                    format!("expected a SCHED_FIFO priority 1 ..= 99, got {prio}"),
                ));
            }
            if rt.thread.is_empty() || rt.thread.len() > 15 {
                return Err(field(
                    f("rt.thread"),
                    format!(
                        "expected a thread name of 1 … 15 bytes, got `{}`",
                        rt.thread
                    ),
                ));
            }
        }
    }
    for (i, p) in file.process.iter().enumerate() {
        for a in &p.after {
            if !names.contains(a) || a == &p.name {
                return Err(field(
                    format!("process[{i}].after"),
                    format!("`{a}` is not another process of this file"),
                ));
            }
        }
    }
    for (k, list) in [
        ("launch.stop_first", &l.stop_first),
        ("launch.stop_last", &l.stop_last),
    ] {
        if let Some(bad) = list.iter().find(|n| !names.contains(*n)) {
            return Err(field(
                k.into(),
                format!("`{bad}` is not a process of this file"),
            ));
        }
    }
    start_order(&file).map_err(|m| field("process.after".into(), m))?;
    Ok(file)
}

/// Process indices in start order: file order, each after the ones it names.
pub fn start_order(file: &LaunchFile) -> Result<Vec<usize>, String> {
    let index: BTreeMap<&str, usize> = file
        .process
        .iter()
        .enumerate()
        .map(|(i, p)| (p.name.as_str(), i))
        .collect();
    let mut order = Vec::new();
    let mut state = vec![0u8; file.process.len()]; // 0 new, 1 visiting, 2 done
    fn visit(
        i: usize,
        file: &LaunchFile,
        index: &BTreeMap<&str, usize>,
        state: &mut [u8],
        order: &mut Vec<usize>,
    ) -> Result<(), String> {
        match state[i] {
            2 => return Ok(()),
            1 => {
                return Err(format!(
                    "`after` makes a cycle through `{}`",
                    file.process[i].name
                ));
            }
            _ => {}
        }
        state[i] = 1;
        for a in &file.process[i].after {
            visit(index[a.as_str()], file, index, state, order)?;
        }
        state[i] = 2;
        order.push(i);
        Ok(())
    }
    for i in 0..file.process.len() {
        visit(i, file, &index, &mut state, &mut order)?;
    }
    Ok(order)
}

/// Process indices in stop order: `stop_first`, then the rest in reverse start order, then
/// `stop_last`.
pub fn stop_order(file: &LaunchFile) -> Vec<usize> {
    let index = |n: &String| {
        file.process
            .iter()
            .position(|p| &p.name == n)
            .expect("validated")
    };
    let mut out: Vec<usize> = file.launch.stop_first.iter().map(index).collect();
    let last: Vec<usize> = file.launch.stop_last.iter().map(index).collect();
    let mut middle = start_order(file).unwrap_or_else(|_| (0..file.process.len()).collect());
    middle.reverse();
    for i in middle {
        if !out.contains(&i) && !last.contains(&i) {
            out.push(i);
        }
    }
    out.extend(last);
    out
}
