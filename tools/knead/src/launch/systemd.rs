//! `knead launch --print-systemd FILE`: the same set as systemd units, for a box that runs the
//! stack as a service — one `knead-<set>-<process>.service` per process (Type=notify with a
//! watchdog for the services that feed it, Restart=, the limits real-time settings need, and
//! the same `KNEAD_RT_*` hand-over) and a `knead-<set>.target` that starts them all.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::PathBuf;

use super::file::LaunchFile;

/// Processes that notify systemd's watchdog (`knead_rt::SystemdNotifier`).
const NOTIFYING: [&str; 3] = ["knead-sim", "knead-estimator", "knead-bridge"];

/// The units as one text, each preceded by a `# file: NAME` line.
pub fn units(file: &LaunchFile, resolved: &[(PathBuf, Vec<String>)]) -> String {
    let set = &file.launch.name;
    let unit = |name: &str| format!("knead-{set}-{name}.service");
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# file: knead-{set}.target\n[Unit]\nDescription=knead {set}: the whole set"
    );
    let wants: Vec<String> = file.process.iter().map(|p| unit(&p.name)).collect();
    let _ = writeln!(
        out,
        "Wants={}\n\n[Install]\nWantedBy=multi-user.target\n",
        wants.join(" ")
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
        if !p.after.is_empty() {
            let after: Vec<String> = p.after.iter().map(|a| unit(a)).collect();
            let _ = writeln!(out, "After={0}\nRequires={0}", after.join(" "));
        }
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
            "\n[Service]\nType={}\nExecStart={}",
            if notify { "notify" } else { "simple" },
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
        if let Some(rt) = &p.rt {
            if let Some(prio) = rt.priority {
                env.insert(knead_rt::env::PRIORITY.into(), prio.to_string());
                let _ = writeln!(out, "LimitRTPRIO={prio}");
            }
            if !rt.cpus.is_empty() {
                let cpus: Vec<String> = rt.cpus.iter().map(|c| c.to_string()).collect();
                env.insert(knead_rt::env::CPUS.into(), cpus.join(","));
                let _ = writeln!(out, "CPUAffinity={}", cpus.join(" "));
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
