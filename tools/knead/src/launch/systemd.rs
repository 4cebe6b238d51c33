//! `knead launch --print-systemd FILE`: the same set as systemd units, for a box that runs the
//! stack as a service — one `knead-<set>-<process>.service` per process (Type=notify with a
//! watchdog for the services that feed it, Restart=, the limits real-time settings need, and
//! the same `KNEAD_RT_*` hand-over), a `knead-<set>-run.service` that makes a fresh run
//! folder at every start, and a `knead-<set>.target` that starts them all.
//!
//! Every unit runs in the directory the units were exported from (`WorkingDirectory=`), so
//! the launch file's relative paths mean what they meant there; binaries are absolute. The
//! run folder is never fixed at export time: the run unit makes `runs/<UTC stamp>-XXXX`
//! (the launch file's `run_dir` with `{stamp}` filled at start, made unique by `mktemp`) and
//! points `runs/latest` at it, and the processes' `{run_dir}` is that link.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::{Path, PathBuf};

use super::file::LaunchFile;

/// The name of the link to the newest run folder (as `knead launch` keeps it).
pub const LATEST: &str = "latest";

/// `{run_dir}` under systemd: the run folder template with its stamp replaced by the link
/// the run unit updates at each start.
pub fn current_run_dir(template: &str) -> String {
    if template.contains("{stamp}") {
        let parent = Path::new(template)
            .parent()
            .map(|p| p.display().to_string())
            .unwrap_or_default();
        if parent.is_empty() {
            LATEST.to_string()
        } else {
            format!("{parent}/{LATEST}")
        }
    } else {
        template.to_string()
    }
}

/// The run unit's command: a fresh folder per start from the template, the link updated.
/// `$` and `%` are doubled for systemd.
fn make_run_dir_command(template: &str) -> String {
    if !template.contains("{stamp}") {
        return format!("/bin/mkdir -p {template}");
    }
    let parent = Path::new(template)
        .parent()
        .map(|p| p.display().to_string())
        .filter(|p| !p.is_empty())
        .unwrap_or_else(|| ".".into());
    let folder = Path::new(template)
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default()
        .replace("{stamp}", "$$(date -u +%%Y%%m%%d-%%H%%M%%S)-XXXX");
    format!(
        "/bin/sh -c 'mkdir -p {parent} && d=$$(mktemp -d {parent}/{folder}) && ln -sfn $${{d##*/}} {parent}/{LATEST}.new && mv -T {parent}/{LATEST}.new {parent}/{LATEST}'"
    )
}

/// Processes that notify systemd's watchdog (`knead_rt::SystemdNotifier`).
const NOTIFYING: [&str; 3] = ["knead-sim", "knead-estimator", "knead-bridge"];

/// The units as one text, each preceded by a `# file: NAME` line; `cwd` (absolute) is their
/// working directory.
pub fn units(file: &LaunchFile, resolved: &[(PathBuf, Vec<String>)], cwd: &Path) -> String {
    let set = &file.launch.name;
    let unit = |name: &str| format!("knead-{set}-{name}.service");
    let run_unit = format!("knead-{set}-run.service");
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# file: knead-{set}.target\n[Unit]\nDescription=knead {set}: the whole set"
    );
    let wants: Vec<String> = std::iter::once(run_unit.clone())
        .chain(file.process.iter().map(|p| unit(&p.name)))
        .collect();
    let _ = writeln!(
        out,
        "Wants={}\n\n[Install]\nWantedBy=multi-user.target\n",
        wants.join(" ")
    );
    let _ = writeln!(
        out,
        "# file: {run_unit}\n[Unit]\nDescription=knead {set}: a fresh run folder for this start\nPartOf=knead-{set}.target\n\n[Service]\nType=oneshot\nRemainAfterExit=yes\nWorkingDirectory={}\nExecStart={}\n",
        cwd.display(),
        make_run_dir_command(&file.launch.run_dir)
    );
    for (p, (program, args)) in file.process.iter().zip(resolved) {
        let base = program.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let notify = NOTIFYING.contains(&base);
        let _ = writeln!(
            out,
            "# file: {}\n[Unit]\nDescription=knead {set}: {}\nPartOf=knead-{set}.target",
            unit(&p.name),
            p.name
        );
        let after: Vec<String> = std::iter::once(run_unit.clone())
            .chain(p.after.iter().map(|a| unit(a)))
            .collect();
        let _ = writeln!(out, "After={0}\nRequires={0}", after.join(" "));
        if p.restart == "on-failure" {
            let _ = writeln!(
                out,
                "StartLimitIntervalSec={}\nStartLimitBurst={}",
                p.restart_window.ceil() as u64,
                p.max_restarts
            );
        }
        let quoted: Vec<String> = std::iter::once(program.display().to_string())
            .chain(args.iter().cloned())
            .map(|a| {
                if a.contains(' ') {
                    format!("\"{a}\"")
                } else {
                    a
                }
            })
            .collect();
        let _ = writeln!(
            out,
            "\n[Service]\nType={}\nWorkingDirectory={}\nExecStart={}",
            if notify { "notify" } else { "simple" },
            cwd.display(),
            quoted.join(" ")
        );
        if notify {
            let _ = writeln!(out, "WatchdogSec=2s");
        }
        let _ = writeln!(
            out,
            "Restart={}\nRestartSec={}\nKillSignal=SIGINT\nTimeoutStopSec={}",
            if p.restart == "on-failure" {
                "on-failure"
            } else {
                "no"
            },
            p.restart_backoff,
            file.launch.shutdown_timeout
        );
        let mut env: BTreeMap<String, String> = p.env.clone();
        if let Ok(prefix) = std::env::var(knead_bus::PREFIX_ENV) {
            env.insert(knead_bus::PREFIX_ENV.into(), prefix);
        }
        // The whole process's CPUs as the launcher sets them (its real-time thread re-pins
        // itself through KNEAD_RT_CPUS); a process with only a real-time thread's CPUs is
        // placed on them whole.
        let rt_cpus = p.rt.as_ref().map_or(&[][..], |r| r.cpus.as_slice());
        let affinity = if p.cpus.is_empty() { rt_cpus } else { &p.cpus };
        if !affinity.is_empty() {
            let _ = writeln!(out, "CPUAffinity={}", join(affinity, " "));
        }
        if let Some(rt) = &p.rt {
            if let Some(prio) = rt.priority {
                env.insert(knead_rt::env::PRIORITY.into(), prio.to_string());
                let _ = writeln!(out, "LimitRTPRIO={prio}");
            }
            if !rt.cpus.is_empty() {
                env.insert(knead_rt::env::CPUS.into(), join(&rt.cpus, ","));
            }
            if rt.mlockall {
                env.insert(knead_rt::env::MLOCKALL.into(), "1".into());
                let _ = writeln!(out, "LimitMEMLOCK=infinity");
            }
        }
        for (k, v) in &env {
            let _ = writeln!(out, "Environment=\"{k}={v}\"");
        }
        let _ = writeln!(out);
    }
    out
}

/// CPU numbers joined by `sep` (systemd's lists take spaces, KNEAD_RT_CPUS commas).
fn join(cpus: &[usize], sep: &str) -> String {
    cpus.iter()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(sep)
}
