//! Real-time settings applied by a process to its own threads. Memory locking does not survive
//! `exec` and a thread that does not exist yet cannot be scheduled from outside, so `knead
//! launch` hands these settings to each process, which applies them here and reports exactly
//! what took effect and why not.
//!
//! ```
//! let report = knead_rt::RtSettings::default().apply_to_current_thread();
//! assert!(report.is_empty(), "nothing asked, nothing reported");
//! ```

use std::fmt;

/// What a thread asks for.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RtSettings {
    /// SCHED_FIFO priority (1 ..= 99); `None` keeps SCHED_OTHER.
    pub fifo_priority: Option<i32>,
    /// CPUs to pin the thread to; empty keeps the inherited set.
    pub cpus: Vec<usize>,
    /// Lock all current and future pages of the process (`mlockall`).
    pub lock_memory: bool,
}

/// The outcome of one setting.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// It took effect.
    Applied(String),
    /// It could not: what and why (the OS error and the likely cause).
    Refused(String),
}

/// Everything [`RtSettings::apply_to_current_thread`] did, in order.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RtReport(pub Vec<Outcome>);

impl RtReport {
    /// True when nothing was asked.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// True when every requested setting took effect.
    pub fn all_applied(&self) -> bool {
        self.0.iter().all(|o| matches!(o, Outcome::Applied(_)))
    }
}

impl fmt::Display for RtReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, o) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str("; ")?;
            }
            match o {
                Outcome::Applied(s) => write!(f, "{s}")?,
                Outcome::Refused(s) => write!(f, "NOT APPLIED: {s}")?,
            }
        }
        Ok(())
    }
}

fn os_error() -> std::io::Error {
    std::io::Error::last_os_error()
}

/// True on a PREEMPT_RT kernel (`/sys/kernel/realtime` = 1).
pub fn preempt_rt() -> bool {
    std::fs::read_to_string("/sys/kernel/realtime").is_ok_and(|s| s.trim() == "1")
}

impl RtSettings {
    /// Parses `"1,3"` into CPUs.
    pub fn parse_cpus(text: &str) -> Result<Vec<usize>, String> {
        text.split(',')
            .filter(|s| !s.trim().is_empty())
            .map(|s| {
                s.trim()
                    .parse::<usize>()
                    .map_err(|_| format!("expected CPU numbers like `1,3`, got `{text}`"))
            })
            .collect()
    }

    /// Applies the settings to the calling thread (and, for memory locking, the process).
    pub fn apply_to_current_thread(&self) -> RtReport {
        let mut out = Vec::new();
        if self.lock_memory {
            // SAFETY: mlockall has no memory-safety preconditions.
            let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
            out.push(if rc == 0 {
                Outcome::Applied("mlockall".into())
            } else {
                Outcome::Refused(format!(
                    "mlockall: {} (raise the memlock limit: ulimit -l unlimited, or LimitMEMLOCK=infinity)",
                    os_error()
                ))
            });
        }
        if !self.cpus.is_empty() {
            // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET writes within it.
            let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
            let max = 8 * std::mem::size_of::<libc::cpu_set_t>();
            let mut bad = None;
            for &c in &self.cpus {
                if c >= max {
                    bad = Some(c);
                } else {
                    // SAFETY: c < CPU_SETSIZE.
                    unsafe { libc::CPU_SET(c, &mut set) };
                }
            }
            let cpus = format!("{:?}", self.cpus);
            out.push(if let Some(c) = bad {
                Outcome::Refused(format!("affinity {cpus}: CPU {c} beyond {max}"))
            } else {
                // SAFETY: pid 0 = the calling thread; `set` is a valid cpu_set_t.
                let rc = unsafe {
                    libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
                };
                if rc == 0 {
                    Outcome::Applied(format!("affinity {cpus}"))
                } else {
                    Outcome::Refused(format!(
                        "affinity {cpus}: {} (is that CPU online?)",
                        os_error()
                    ))
                }
            });
        }
        if let Some(p) = self.fifo_priority {
            out.push(if !(1..=99).contains(&p) {
                Outcome::Refused(format!("SCHED_FIFO {p}: priorities are 1 ..= 99"))
            } else {
                let param = libc::sched_param { sched_priority: p };
                // SAFETY: pid 0 = the calling thread; `param` is valid.
                let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
                if rc == 0 {
                    let kernel = if preempt_rt() { "PREEMPT_RT" } else { "not a PREEMPT_RT kernel" };
                    Outcome::Applied(format!("SCHED_FIFO {p} ({kernel})"))
                } else {
                    Outcome::Refused(format!(
                        "SCHED_FIFO {p}: {} (needs CAP_SYS_NICE or an rtprio limit: ulimit -r 99, or LimitRTPRIO=99)",
                        os_error()
                    ))
                }
            });
        }
        RtReport(out)
    }
}

/// The calling thread's scheduling policy and priority, as the kernel reports it.
pub fn current_scheduling() -> (i32, i32) {
    // SAFETY: pid 0 = the calling thread; `param` is written by the call.
    unsafe {
        let policy = libc::sched_getscheduler(0);
        let mut param = libc::sched_param { sched_priority: 0 };
        libc::sched_getparam(0, &mut param);
        (policy, param.sched_priority)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_go_through_the_environment_and_back() {
        let s = RtSettings {
            fifo_priority: Some(90),
            cpus: vec![1, 3],
            lock_memory: true,
        };
        let vars = s.to_env();
        let lookup = |k: &str| vars.iter().find(|(n, _)| *n == k).map(|(_, v)| v.clone());
        assert_eq!(RtSettings::from_vars(lookup).unwrap(), Some(s));
        assert!(RtSettings::default().to_env().is_empty());
        assert_eq!(RtSettings::from_vars(|_| None).unwrap(), None);
    }

    #[test]
    fn cpus_parse_and_bad_requests_are_refused_with_a_reason() {
        assert_eq!(RtSettings::parse_cpus("0, 1").unwrap(), vec![0, 1]);
        assert!(RtSettings::parse_cpus("a").is_err());
        let r = RtSettings {
            fifo_priority: Some(120),
            cpus: vec![100_000],
            lock_memory: false,
        }
        .apply_to_current_thread();
        assert!(!r.all_applied());
        let text = r.to_string();
        assert!(
            text.contains("1 ..= 99") && text.contains("CPU 100000"),
            "{text}"
        );
    }

    #[test]
    fn affinity_to_cpu_0_takes_effect_in_a_thread() {
        std::thread::spawn(|| {
            let r = RtSettings {
                cpus: vec![0],
                ..RtSettings::default()
            }
            .apply_to_current_thread();
            assert!(r.all_applied(), "{r}");
        })
        .join()
        .unwrap();
    }
}

/// Environment variables through which `knead launch` hands a process its real-time settings.
pub mod env {
    /// SCHED_FIFO priority (1 ..= 99).
    pub const PRIORITY: &str = "KNEAD_RT_PRIORITY";
    /// CPUs, e.g. `1,3`.
    pub const CPUS: &str = "KNEAD_RT_CPUS";
    /// `1`: mlockall.
    pub const MLOCKALL: &str = "KNEAD_RT_MLOCKALL";
}

impl RtSettings {
    /// The environment that hands these settings to a child ([`env`]; what
    /// [`RtSettings::from_env`] reads back).
    pub fn to_env(&self) -> Vec<(&'static str, String)> {
        let mut out = Vec::new();
        if let Some(p) = self.fifo_priority {
            out.push((env::PRIORITY, p.to_string()));
        }
        if !self.cpus.is_empty() {
            let cpus: Vec<String> = self.cpus.iter().map(|c| c.to_string()).collect();
            out.push((env::CPUS, cpus.join(",")));
        }
        if self.lock_memory {
            out.push((env::MLOCKALL, "1".to_string()));
        }
        out
    }

    /// The settings handed over in the environment ([`env`]); `None` when none were.
    pub fn from_env() -> Result<Option<RtSettings>, String> {
        Self::from_vars(|k| std::env::var(k).ok())
    }

    /// [`RtSettings::from_env`] on variables looked up by `var` (the environment, or a list).
    pub fn from_vars(var: impl Fn(&str) -> Option<String>) -> Result<Option<RtSettings>, String> {
        let priority = match var(env::PRIORITY) {
            Some(p) => Some(p.trim().parse::<i32>().map_err(|_| {
                format!("{}: expected a priority 1 ..= 99, got `{p}`", env::PRIORITY)
            })?),
            None => None,
        };
        let cpus = match var(env::CPUS) {
            Some(c) => Self::parse_cpus(&c).map_err(|e| format!("{}: {e}", env::CPUS))?,
            None => Vec::new(),
        };
        let lock_memory = var(env::MLOCKALL).is_some_and(|v| v == "1");
        let s = RtSettings {
            fifo_priority: priority,
            cpus,
            lock_memory,
        };
        Ok((s != RtSettings::default()).then_some(s))
    }
}

/// Names the calling thread (as `/proc/PID/task/TID/comm` shows it; at most 15 bytes), so a
/// launcher can find and check the thread it handed settings for.
pub fn name_current_thread(name: &str) {
    let mut bytes: Vec<u8> = name.bytes().take(15).collect();
    bytes.push(0);
    // SAFETY: PR_SET_NAME reads a NUL-terminated string of at most 16 bytes.
    unsafe { libc::prctl(libc::PR_SET_NAME, bytes.as_ptr() as libc::c_ulong, 0, 0, 0) };
}

/// Names the calling thread `thread` and applies the settings from the environment to it;
/// prints what took effect (prefixed with `who`). Returns the report.
pub fn apply_from_env(who: &str, thread: &str) -> RtReport {
    name_current_thread(thread);
    match RtSettings::from_env() {
        Ok(Some(s)) => {
            let r = s.apply_to_current_thread();
            eprintln!("{who}: real-time settings of thread {thread}: {r}");
            r
        }
        Ok(None) => RtReport::default(),
        Err(e) => {
            eprintln!("{who}: {e}; running without real-time settings");
            RtReport(vec![Outcome::Refused(e)])
        }
    }
}

/// systemd's notification socket (`Type=notify`, `WatchdogSec=`): READY=1 once, WATCHDOG=1 at
/// half the watchdog period. Does nothing outside systemd.
pub struct SystemdNotifier {
    socket: Option<(std::os::unix::net::UnixDatagram, std::path::PathBuf)>,
    period: Option<std::time::Duration>,
    last: std::time::Instant,
}

impl SystemdNotifier {
    /// From `NOTIFY_SOCKET` and `WATCHDOG_USEC`.
    pub fn from_env() -> Self {
        let socket = std::env::var_os("NOTIFY_SOCKET").and_then(|p| {
            let path = std::path::PathBuf::from(p);
            std::os::unix::net::UnixDatagram::unbound()
                .ok()
                .map(|s| (s, path))
        });
        let period = std::env::var("WATCHDOG_USEC")
            .ok()
            .and_then(|u| u.parse::<u64>().ok())
            .map(|u| std::time::Duration::from_micros(u / 2));
        Self {
            socket,
            period,
            last: std::time::Instant::now(),
        }
    }

    fn send(&self, msg: &str) {
        if let Some((s, path)) = &self.socket {
            let _ = s.send_to(msg.as_bytes(), path);
        }
    }

    /// READY=1.
    pub fn ready(&self) {
        self.send("READY=1");
    }

    /// WATCHDOG=1 when half the period has passed; call from the main loop (not a hot tick).
    pub fn keep_alive(&mut self) {
        if let Some(p) = self.period
            && self.last.elapsed() >= p
        {
            self.last = std::time::Instant::now();
            self.send("WATCHDOG=1");
        }
    }
}
