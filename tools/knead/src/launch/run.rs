//! The supervisor of `knead launch`: starts the set in order with readiness, hands each
//! process its real-time settings and checks them through /proc, restarts per policy, tears
//! the set down in order on a signal, a required exit or the duration, and prints a summary.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use knead_blocks::{BlockKind, RobotState, with_block};
use knead_bus::BusNode;

use super::file::{LaunchFile, ProcessSpec, RtSpec, start_order, stop_order};

/// When a run ends by itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RunLength {
    /// Until SIGINT/SIGTERM or a required exit.
    Open,
    /// After this much scene time (from `robot/state`).
    Scene(Duration),
    /// After this much wall time.
    Wall(Duration),
}

/// Parses `20s`, `500ms`, `2m` (scene time) or `wall:20s`.
pub fn parse_length(text: &str) -> Result<RunLength, String> {
    let (wall, t) = match text.strip_prefix("wall:") {
        Some(t) => (true, t),
        None => (false, text),
    };
    let (num, scale) = if let Some(n) = t.strip_suffix("ms") {
        (n, 1e-3)
    } else if let Some(n) = t.strip_suffix('s') {
        (n, 1.0)
    } else if let Some(n) = t.strip_suffix('m') {
        (n, 60.0)
    } else {
        (t, 1.0)
    };
    let v: f64 = num.trim().parse().map_err(|_| {
        format!("--duration: expected e.g. `20s`, `500ms` or `wall:20s`, got `{text}`")
    })?;
    if !(v.is_finite() && v > 0.0 && v * scale <= 86_400.0) {
        return Err(format!(
            "--duration: expected a positive span of at most a day, got `{text}`"
        ));
    }
    let d = Duration::from_secs_f64(v * scale);
    Ok(if wall {
        RunLength::Wall(d)
    } else {
        RunLength::Scene(d)
    })
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

fn install_signal_handlers() {
    // SAFETY: the handler only stores to an atomic (async-signal-safe).
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
}

/// One supervised process.
struct Proc {
    spec: ProcessSpec,
    program: PathBuf,
    args: Vec<String>,
    pid: Option<i32>,
    restarts: Vec<Instant>,
    restart_at: Option<Instant>,
    last_status: Option<String>,
    cpu: Duration,
    failed: bool,
}

/// What a process's run came to.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ProcessSummary {
    /// Name.
    pub name: String,
    /// How it last ended.
    pub exit: String,
    /// Restarts.
    pub restarts: usize,
    /// User + system CPU time of all its runs (s).
    pub cpu_s: f64,
    /// `cpu_s` over the set's wall time: the share of one core it used (2.0 = two cores).
    pub cpu_share: f64,
}

/// The launcher's report.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RunSummary {
    /// Why the run ended.
    pub ended_by: String,
    /// Per process.
    pub processes: Vec<ProcessSummary>,
    /// Seconds from the first start until every process was ready.
    pub startup_s: f64,
    /// Seconds of the shutdown.
    pub shutdown_s: f64,
    /// Seconds from the first start to the end of the shutdown.
    pub wall_s: f64,
    /// The run folder.
    pub run_dir: PathBuf,
    /// Real-time settings as checked through /proc.
    pub rt: Vec<String>,
}

fn status_text(status: i32) -> String {
    if libc::WIFEXITED(status) {
        format!("exit {}", libc::WEXITSTATUS(status))
    } else if libc::WIFSIGNALED(status) {
        format!("signal {}", libc::WTERMSIG(status))
    } else {
        format!("status {status}")
    }
}

fn failed(status: i32) -> bool {
    !(libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0)
}

/// Reaps `pid` if it ended: (status, CPU time).
fn reap(pid: i32, block: bool) -> Option<(i32, Duration)> {
    let mut status = 0;
    // SAFETY: a zeroed rusage is valid; wait4 writes both outputs.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let flags = if block { 0 } else { libc::WNOHANG };
    // SAFETY: waiting for our own child.
    let r = unsafe { libc::wait4(pid, &mut status, flags, &mut usage) };
    if r == pid {
        let t = |tv: libc::timeval| Duration::new(tv.tv_sec as u64, tv.tv_usec as u32 * 1000);
        Some((status, t(usage.ru_utime) + t(usage.ru_stime)))
    } else {
        None
    }
}

fn rt_env(rt: &RtSpec, cmd: &mut Command) {
    if let Some(p) = rt.priority {
        cmd.env(knead_rt::env::PRIORITY, p.to_string());
    }
    if !rt.cpus.is_empty() {
        let cpus: Vec<String> = rt.cpus.iter().map(|c| c.to_string()).collect();
        cmd.env(knead_rt::env::CPUS, cpus.join(","));
    }
    if rt.mlockall {
        cmd.env(knead_rt::env::MLOCKALL, "1");
    }
}

/// The child's CPU affinity, set between fork and exec so that every thread the binary
/// makes inherits it. A list with no online CPU fails the spawn (EINVAL), named by the
/// caller; offline CPUs beside an online one are dropped by the kernel, so `--check` and
/// the real-time report name them.
fn pin_before_exec(cmd: &mut Command, cpus: &[usize]) {
    use std::os::unix::process::CommandExt;
    // SAFETY: an all-zero cpu_set_t is the empty set; CPU_SET is given numbers ≤ MAX_CPU
    // (checked when the file was read), inside the set's 1024 bits.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &c in cpus {
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    // SAFETY: sched_setaffinity is async-signal-safe and touches only the set, which the
    // closure owns; nothing is allocated between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0 {
                Ok(())
            } else {
                Err(std::io::Error::last_os_error())
            }
        });
    }
}

fn spawn(p: &mut Proc) -> Result<(), String> {
    let mut cmd = Command::new(&p.program);
    // `{restart}`: how often this process was restarted (so a restarted recorder writes a new
    // file instead of overwriting the one a recovery needs).
    let restart = p.restarts.len().to_string();
    cmd.args(p.args.iter().map(|a| a.replace("{restart}", &restart)))
        .envs(&p.spec.env)
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .stdout(Stdio::piped());
    if let Some(rt) = &p.spec.rt {
        rt_env(rt, &mut cmd);
    }
    if !p.spec.cpus.is_empty() {
        pin_before_exec(&mut cmd, &p.spec.cpus);
    }
    let mut child = cmd.spawn().map_err(|e| {
        let pin = if p.spec.cpus.is_empty() {
            String::new()
        } else {
            format!(" pinned to CPUs {:?} (`cpus`)", p.spec.cpus)
        };
        format!(
            "{}: cannot start {}{pin}: {e}",
            p.spec.name,
            p.program.display()
        )
    })?;
    let pid = child.id() as i32;
    // Each line of the child's output, prefixed with its name.
    for stream in [
        child
            .stderr
            .take()
            .map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
        child
            .stdout
            .take()
            .map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
    ]
    .into_iter()
    .flatten()
    {
        let name = p.spec.name.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stream).lines().map_while(Result::ok) {
                eprintln!("[{name}] {line}");
            }
        });
    }
    // The Child handle is dropped without waiting: `reap` collects the status and CPU time.
    drop(child);
    p.pid = Some(pid);
    eprintln!("knead launch: started {} (pid {pid})", p.spec.name);
    Ok(())
}

/// True when every `ready_services` service has a publisher.
fn ready(node: &BusNode, p: &ProcessSpec) -> bool {
    p.ready_services.iter().all(|s| {
        BlockKind::ALL
            .into_iter()
            .find(|k| k.service() == s)
            .is_some_and(|kind| {
                with_block!(kind, B => node.subscriber::<B>().on_service(kind.service()).create().map(|sub| sub.publisher_count() > 0).unwrap_or(false))
            })
    })
}

/// The thread of `pid` named `name`: (tid, policy, rt priority, allowed CPUs).
fn thread_settings(pid: i32, name: &str) -> Option<(i32, i32, i32, String)> {
    let dir = format!("/proc/{pid}/task");
    for entry in std::fs::read_dir(&dir).ok()?.flatten() {
        let tid: i32 = entry.file_name().to_str()?.parse().ok()?;
        let comm = std::fs::read_to_string(entry.path().join("comm")).ok()?;
        if comm.trim() != name {
            continue;
        }
        let stat = std::fs::read_to_string(entry.path().join("stat")).ok()?;
        // Fields after the parenthesised comm: state is field 3; rt_priority 40, policy 41.
        let rest = &stat[stat.rfind(')')? + 2..];
        let f: Vec<&str> = rest.split_whitespace().collect();
        let rt_priority: i32 = f.get(40 - 3)?.parse().ok()?;
        let policy: i32 = f.get(41 - 3)?.parse().ok()?;
        let status = std::fs::read_to_string(entry.path().join("status")).ok()?;
        let cpus = status
            .lines()
            .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
            .unwrap_or("?")
            .trim()
            .to_string();
        return Some((tid, policy, rt_priority, cpus));
    }
    None
}

/// The CPUs of a `Cpus_allowed_list` ("0-2,5"), ascending.
fn cpu_list(text: &str) -> Option<Vec<usize>> {
    let mut cpus = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        match part.split_once('-') {
            Some((a, b)) => cpus.extend(a.parse::<usize>().ok()?..=b.parse::<usize>().ok()?),
            None => cpus.push(part.parse().ok()?),
        }
    }
    cpus.sort_unstable();
    cpus.dedup();
    Some(cpus)
}

fn locked_kb(pid: i32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmLck:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

/// What took effect for `p`, from /proc.
fn verify_rt(p: &Proc) -> Option<String> {
    let rt = p.spec.rt.as_ref()?;
    let pid = p.pid?;
    let mut found = None;
    for _ in 0..100 {
        found = thread_settings(pid, &rt.thread);
        if found.is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let Some((tid, policy, prio, cpus)) = found else {
        return Some(format!(
            "{}: no thread named `{}` in /proc/{pid}/task: nothing could be checked",
            p.spec.name, rt.thread
        ));
    };
    let mut parts = vec![format!("{}: thread {} (tid {tid})", p.spec.name, rt.thread)];
    if let Some(want) = rt.priority {
        let ok = policy == libc::SCHED_FIFO && prio == want;
        parts.push(if ok {
            format!("SCHED_FIFO {prio} ✓")
        } else {
            format!("SCHED_FIFO {want} NOT in effect (policy {policy}, priority {prio})")
        });
    }
    if !rt.cpus.is_empty() {
        let mut wanted = rt.cpus.clone();
        wanted.sort_unstable();
        wanted.dedup();
        let want: Vec<String> = wanted.iter().map(|c| c.to_string()).collect();
        let want = want.join(",");
        parts.push(if cpu_list(&cpus).as_ref() == Some(&wanted) {
            format!("CPUs {cpus} ✓")
        } else {
            format!("CPUs {want} NOT in effect (allowed: {cpus})")
        });
    }
    if rt.mlockall {
        parts.push(match locked_kb(pid) {
            Some(kb) if kb > 0 => format!("mlockall ✓ ({kb} kB locked)"),
            _ => "mlockall NOT in effect (VmLck 0 kB)".to_string(),
        });
    }
    Some(parts.join(", "))
}

/// Facts about this machine that decide whether real-time settings can take effect.
pub fn rt_preconditions(file: &LaunchFile) -> (Vec<String>, Vec<String>) {
    let mut facts = Vec::new();
    let mut problems = Vec::new();
    let wants_prio = file
        .process
        .iter()
        .filter_map(|p| p.rt.as_ref()?.priority)
        .max();
    let wants_lock = file
        .process
        .iter()
        .any(|p| p.rt.as_ref().is_some_and(|r| r.mlockall));
    let mut wants_cpus: Vec<usize> = file
        .process
        .iter()
        .flat_map(|p| {
            let rt = p.rt.iter().flat_map(|r| r.cpus.iter());
            rt.chain(p.cpus.iter()).copied()
        })
        .collect();
    wants_cpus.sort_unstable();
    wants_cpus.dedup();
    // Affinity alone (a process's `cpus`, a thread's `rt.cpus`) asks for no real-time
    // kernel; SCHED_FIFO and locked memory do.
    let wants_rt = wants_prio.is_some() || wants_lock;
    if !wants_rt && wants_cpus.is_empty() {
        return (facts, problems);
    }
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    let limit = |res| {
        // SAFETY: a zeroed rlimit is valid; getrlimit writes it.
        let mut r: libc::rlimit = unsafe { std::mem::zeroed() };
        // SAFETY: valid resource and pointer.
        unsafe { libc::getrlimit(res, &mut r) };
        r.rlim_cur
    };
    let rt_kernel = knead_rt::preempt_rt();
    if wants_rt {
        facts.push(format!(
            "kernel: {}",
            if rt_kernel {
                "PREEMPT_RT"
            } else {
                "not PREEMPT_RT (/sys/kernel/realtime absent or 0)"
            }
        ));
        if !rt_kernel {
            problems.push(
            "the kernel is not PREEMPT_RT: SCHED_FIFO still applies, without its latency bounds"
                .into(),
        );
        }
    }
    if let Some(p) = wants_prio {
        let rtprio = limit(libc::RLIMIT_RTPRIO);
        facts.push(format!(
            "RLIMIT_RTPRIO {rtprio}{}",
            if root { " (root: not needed)" } else { "" }
        ));
        if !root && (rtprio as i64) < p as i64 {
            problems.push(format!("SCHED_FIFO {p} needs RLIMIT_RTPRIO ≥ {p} (ulimit -r, LimitRTPRIO=) or CAP_SYS_NICE; it is {rtprio}"));
        }
    }
    if wants_lock {
        let memlock = limit(libc::RLIMIT_MEMLOCK);
        let unlimited = memlock == libc::RLIM_INFINITY;
        facts.push(format!(
            "RLIMIT_MEMLOCK {}",
            if unlimited {
                "unlimited".into()
            } else {
                format!("{memlock} bytes")
            }
        ));
        if !root && !unlimited {
            problems.push("mlockall needs RLIMIT_MEMLOCK unlimited (ulimit -l unlimited, LimitMEMLOCK=infinity) or CAP_IPC_LOCK".into());
        }
    }
    // The kernel's list, not this process's affinity mask: isolcpus= takes the isolated CPUs
    // out of the mask, and they are exactly the ones a real-time thread is pinned to.
    let online = std::fs::read_to_string("/sys/devices/system/cpu/online")
        .ok()
        .and_then(|t| cpu_list(t.trim()))
        .unwrap_or_else(|| {
            let n = std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1);
            (0..n).collect()
        });
    let offline: Vec<String> = wants_cpus
        .iter()
        .filter(|c| !online.contains(c))
        .map(|c| c.to_string())
        .collect();
    if !offline.is_empty() {
        problems.push(format!(
            "CPU{} {} {} not online (online: {})",
            if offline.len() > 1 { "s" } else { "" },
            offline.join(", "),
            if offline.len() > 1 { "are" } else { "is" },
            online
                .iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(",")
        ));
    }
    // A SCHED_FIFO thread pinned to CPUs should have them to itself: isolated from the
    // scheduler's load balancing (isolcpus=) so nothing else is placed there.
    let isolated = std::fs::read_to_string("/sys/devices/system/cpu/isolated")
        .ok()
        .and_then(|t| cpu_list(t.trim()))
        .unwrap_or_default();
    for p in &file.process {
        if let Some(rt) = &p.rt
            && rt.priority.is_some()
        {
            let shared: Vec<String> = rt
                .cpus
                .iter()
                .filter(|c| !isolated.contains(c))
                .map(|c| c.to_string())
                .collect();
            if shared.is_empty() {
                if !rt.cpus.is_empty() {
                    facts.push(format!("{}: CPUs {:?} isolated", p.name, rt.cpus));
                }
            } else {
                problems.push(format!(
                    "{}: CPU {} is not isolated: add `isolcpus={1} nohz_full={1} rcu_nocbs={1}` to the kernel command line so nothing else runs there",
                    p.name,
                    shared.join(",")
                ));
            }
        }
    }
    (facts, problems)
}

/// Runs the set until it ends; the summary.
pub fn run(
    file: &LaunchFile,
    resolved: Vec<(PathBuf, Vec<String>)>,
    run_dir: PathBuf,
    length: RunLength,
) -> Result<RunSummary, String> {
    install_signal_handlers();
    let config = knead_bus::bus_config();
    let cleaned = knead_bus::cleanup_dead_nodes(&config);
    if cleaned.removed > 0 {
        eprintln!(
            "knead launch: removed the stale resources of {} dead node(s)",
            cleaned.removed
        );
    }
    let node = BusNode::create("knead-launch").map_err(|e| e.to_string())?;
    let states = node
        .subscriber::<RobotState>()
        .create()
        .map_err(|e| e.to_string())?;
    let mut procs: Vec<Proc> = file
        .process
        .iter()
        .zip(resolved)
        .map(|(spec, (program, args))| Proc {
            spec: spec.clone(),
            program,
            args,
            pid: None,
            restarts: Vec::new(),
            restart_at: None,
            last_status: None,
            cpu: Duration::ZERO,
            failed: false,
        })
        .collect();
    let start = Instant::now();
    let mut rt_report = Vec::new();
    let ready_timeout = Duration::from_secs_f64(file.launch.ready_timeout);
    let mut ended_by = None;
    for i in start_order(file)? {
        spawn(&mut procs[i])?;
        let t0 = Instant::now();
        while !ready(&node, &procs[i].spec) {
            if let Some((status, cpu)) = procs[i].pid.and_then(|pid| reap(pid, false)) {
                procs[i].pid = None;
                procs[i].cpu += cpu;
                procs[i].last_status = Some(status_text(status));
                ended_by = Some(format!(
                    "{} exited while starting ({})",
                    procs[i].spec.name,
                    status_text(status)
                ));
                break;
            }
            if t0.elapsed() > ready_timeout || STOP.load(Ordering::Relaxed) {
                ended_by = Some(if STOP.load(Ordering::Relaxed) {
                    "signal during start-up".to_string()
                } else {
                    format!(
                        "{} was not ready within {:.0} s (services {:?})",
                        procs[i].spec.name,
                        ready_timeout.as_secs_f64(),
                        procs[i].spec.ready_services
                    )
                });
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        if ended_by.is_some() {
            break;
        }
        if let Some(r) = verify_rt(&procs[i]) {
            eprintln!("knead launch: real-time: {r}");
            rt_report.push(r);
        }
    }
    let startup_s = start.elapsed().as_secs_f64();
    if ended_by.is_none() {
        eprintln!(
            "knead launch: {} processes ready in {startup_s:.2} s",
            procs.len()
        );
    }
    let run_start = Instant::now();
    let mut scene_t0: Option<i64> = None;
    while ended_by.is_none() {
        if STOP.load(Ordering::Relaxed) {
            ended_by = Some("SIGINT/SIGTERM".into());
            break;
        }
        match length {
            RunLength::Wall(d) if run_start.elapsed() >= d => {
                ended_by = Some(format!("wall-time duration {:.1} s", d.as_secs_f64()));
                break;
            }
            RunLength::Scene(d) => {
                if let Ok(Some(s)) = states.latest() {
                    let t = s.header.scene_time_ns;
                    let t0 = *scene_t0.get_or_insert(t.min(0));
                    if (t - t0) as f64 * 1e-9 >= d.as_secs_f64() {
                        ended_by = Some(format!("scene-time duration {:.1} s", d.as_secs_f64()));
                        break;
                    }
                }
            }
            _ => {}
        }
        let now = Instant::now();
        for p in procs.iter_mut() {
            if let Some(pid) = p.pid
                && let Some((status, cpu)) = reap(pid, false)
            {
                p.pid = None;
                p.cpu += cpu;
                p.last_status = Some(status_text(status));
                let window = Duration::from_secs_f64(p.spec.restart_window);
                p.restarts.retain(|t| now.duration_since(*t) <= window);
                if p.spec.restart == "on-failure"
                    && failed(status)
                    && (p.restarts.len() as u32) < p.spec.max_restarts
                {
                    let backoff = p.spec.restart_backoff * 2f64.powi(p.restarts.len() as i32);
                    eprintln!(
                        "knead launch: {} ended ({}); restarting in {backoff:.2} s",
                        p.spec.name,
                        status_text(status)
                    );
                    p.restart_at = Some(now + Duration::from_secs_f64(backoff));
                } else if p.spec.required {
                    ended_by = Some(format!(
                        "required process {} ended ({})",
                        p.spec.name,
                        status_text(status)
                    ));
                } else {
                    p.failed = failed(status);
                    eprintln!(
                        "knead launch: {} ended ({}); not restarted",
                        p.spec.name,
                        status_text(status)
                    );
                }
            }
            if p.pid.is_none()
                && let Some(at) = p.restart_at
                && now >= at
            {
                p.restart_at = None;
                p.restarts.push(now);
                knead_bus::cleanup_dead_nodes(&config);
                spawn(p)?;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let ended_by = ended_by.unwrap_or_default();
    eprintln!("knead launch: stopping ({ended_by})");
    let shutdown_start = Instant::now();
    let timeout = Duration::from_secs_f64(file.launch.shutdown_timeout);
    for i in stop_order(file) {
        let p = &mut procs[i];
        p.restart_at = None;
        let Some(pid) = p.pid else { continue };
        // SAFETY: a signal to our own child.
        unsafe { libc::kill(pid, libc::SIGINT) };
        let t0 = Instant::now();
        let mut done = None;
        while t0.elapsed() < timeout {
            if let Some(r) = reap(pid, false) {
                done = Some(r);
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let (status, cpu) = match done {
            Some(r) => r,
            None => {
                eprintln!(
                    "knead launch: {} did not stop within {:.1} s: SIGKILL",
                    p.spec.name,
                    timeout.as_secs_f64()
                );
                // SAFETY: a signal to our own child.
                unsafe { libc::kill(pid, libc::SIGKILL) };
                reap(pid, true).unwrap_or((0, Duration::ZERO))
            }
        };
        p.pid = None;
        p.cpu += cpu;
        p.last_status = Some(status_text(status));
    }
    let shutdown_s = shutdown_start.elapsed().as_secs_f64();
    let wall_s = start.elapsed().as_secs_f64();
    knead_bus::cleanup_dead_nodes(&config);
    Ok(RunSummary {
        ended_by,
        processes: procs
            .iter()
            .map(|p| ProcessSummary {
                name: p.spec.name.clone(),
                exit: p
                    .last_status
                    .clone()
                    .unwrap_or_else(|| "not started".into()),
                restarts: p.restarts.len(),
                cpu_s: p.cpu.as_secs_f64(),
                cpu_share: p.cpu.as_secs_f64() / wall_s.max(1e-9),
            })
            .collect(),
        startup_s,
        shutdown_s,
        wall_s,
        run_dir,
        rt: rt_report,
    })
}

/// Placeholders of process arguments.
pub fn expand(arg: &str, vars: &BTreeMap<&str, String>) -> String {
    let mut out = arg.to_string();
    for (k, v) in vars {
        out = out.replace(&format!("{{{k}}}"), v);
    }
    out
}

/// A workspace binary beside `knead`, or a path, always as an absolute path: the launcher
/// runs exactly the binaries a launch file names, never through a shell or `$PATH`.
pub fn resolve_binary(name: &str) -> Option<PathBuf> {
    if name.contains('/') {
        return std::fs::canonicalize(name).ok().filter(|p| p.is_file());
    }
    let exe = std::env::current_exe().ok()?;
    let p = exe.with_file_name(name);
    p.exists().then_some(p)
}

/// `YYYYMMDD-HHMMSS` (UTC).
pub fn utc_stamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as libc::time_t)
        .unwrap_or(0);
    // SAFETY: gmtime_r writes the zeroed tm from a valid time_t.
    let mut tm: libc::tm = unsafe { std::mem::zeroed() };
    unsafe { libc::gmtime_r(&secs, &mut tm) };
    format!(
        "{:04}{:02}{:02}-{:02}{:02}{:02}",
        tm.tm_year + 1900,
        tm.tm_mon + 1,
        tm.tm_mday,
        tm.tm_hour,
        tm.tm_min,
        tm.tm_sec
    )
}

/// Unused-path guard for the doc: the run folder is created before the processes start.
pub fn ensure_dir(dir: &Path) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))
}

#[cfg(test)]
mod tests {
    use super::cpu_list;

    #[test]
    fn cpu_lists_expand_their_ranges() {
        assert_eq!(cpu_list("1"), Some(vec![1]));
        assert_eq!(cpu_list("0-2,5"), Some(vec![0, 1, 2, 5]));
        assert_eq!(cpu_list("3,1-2"), Some(vec![1, 2, 3]));
        assert_eq!(cpu_list("x"), None);
    }
}
