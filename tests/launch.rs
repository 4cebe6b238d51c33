//! `knead launch` with test processes: a required exit tears the set down, on-failure
//! restarts with back-off up to its limit, the stop order is honoured, a kill -9'ed node's
//! stale resources are removed on the next launch, and malformed launch files are refused
//! with the file and the field.

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use knead_bus::PREFIX_ENV;
use knead_tests::{Guarded, TestBus, output_ok, wait_until, workspace_bin, workspace_root};

const PEER: &str = env!("CARGO_BIN_EXE_knead-test-peer");

fn launch(bus: &TestBus, file: &Path, extra: &[&str]) -> Output {
    Command::new(workspace_bin("knead"))
        .arg("launch")
        .arg(file)
        .args(extra)
        .env(PREFIX_ENV, &bus.prefix)
        .output()
        .unwrap()
}

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn a_required_exit_tears_the_set_down() {
    let bus = TestBus::new("lreq");
    let dir = tempfile::tempdir().unwrap();
    let order = dir.path().join("order");
    let file = write(
        dir.path(),
        "l.toml",
        &format!(
            r#"[launch]
name = "t"
run_dir = "{run}"
[[process]]
name = "waiter"
binary = "{PEER}"
args = ["wait-signal", "waiter", "{order}"]
required = false
[[process]]
name = "quitter"
binary = "{PEER}"
args = ["exit-after", "300", "0"]
"#,
            run = dir.path().join("run").display(),
            order = order.display()
        ),
    );
    let out = launch(&bus, &file, &[]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("ended by required process quitter ended (exit 0)"),
        "{text}"
    );
    assert_eq!(
        std::fs::read_to_string(&order).unwrap(),
        "waiter\n",
        "the others were stopped"
    );
    assert!(
        text.lines()
            .any(|l| l.starts_with("waiter") && l.contains("exit 0")),
        "{text}"
    );
}

#[test]
fn on_failure_restarts_with_back_off_up_to_the_limit() {
    let bus = TestBus::new("lrestart");
    let dir = tempfile::tempdir().unwrap();
    let file = write(
        dir.path(),
        "l.toml",
        &format!(
            r#"[launch]
name = "t"
run_dir = "{run}"
[[process]]
name = "flaky"
binary = "{PEER}"
args = ["exit-after", "50", "3"]
required = false
restart = "on-failure"
max_restarts = 2
restart_window = 60.0
restart_backoff = 0.1
"#,
            run = dir.path().join("run").display()
        ),
    );
    let out = launch(&bus, &file, &["--duration", "wall:2s"]);
    let text = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        text.lines()
            .any(|l| l.starts_with("flaky") && l.contains("exit 3") && l.contains(" 2 ")),
        "{text}"
    );
    assert!(
        err.contains("restarting in 0.10 s") && err.contains("restarting in 0.20 s"),
        "{err}"
    );
    assert!(err.contains("flaky ended (exit 3); not restarted"), "{err}");
}

#[test]
fn sigterm_stops_in_the_configured_order() {
    let bus = TestBus::new("lorder");
    let dir = tempfile::tempdir().unwrap();
    let order = dir.path().join("order");
    let proc = |name: &str| {
        format!(
            "[[process]]\nname = \"{name}\"\nbinary = \"{PEER}\"\nargs = [\"wait-signal\", \"{name}\", \"{}\"]\n",
            order.display()
        )
    };
    let file = write(
        dir.path(),
        "l.toml",
        &format!(
            "[launch]\nname = \"t\"\nrun_dir = \"{}\"\nstop_first = [\"c\"]\nstop_last = [\"a\"]\n{}{}{}",
            dir.path().join("run").display(),
            proc("a"),
            proc("b"),
            proc("c")
        ),
    );
    let mut child = Guarded::spawn(
        Command::new(workspace_bin("knead"))
            .arg("launch")
            .arg(&file)
            .env(PREFIX_ENV, &bus.prefix)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped()),
    );
    // All three started once each has its node on the bus.
    let config = knead_bus::bus_config_with_prefix(&bus.prefix);
    assert!(wait_until(
        Duration::from_secs(20),
        || knead_bus::cleanup_dead_nodes(&config).alive >= 4
    ));
    child.signal(libc::SIGTERM);
    let status = child
        .wait_timeout(Duration::from_secs(20))
        .expect("launcher exits");
    assert!(status.success(), "a SIGTERM'd run is a clean end");
    assert_eq!(std::fs::read_to_string(&order).unwrap(), "c\nb\na\n");
}

#[test]
fn stale_resources_of_a_killed_node_are_removed_on_the_next_launch() {
    let bus = TestBus::new("lstale");
    let mut peer = Guarded::spawn(
        Command::new(PEER)
            .args(["publish-until-killed", "1000"])
            .env(PREFIX_ENV, &bus.prefix)
            .stdout(Stdio::piped()),
    );
    assert_eq!(peer.stdout_line(), "ready");
    peer.signal(libc::SIGKILL);
    let _ = peer.wait_timeout(Duration::from_secs(5));
    let dir = tempfile::tempdir().unwrap();
    let file = write(
        dir.path(),
        "l.toml",
        &format!(
            "[launch]\nname = \"t\"\nrun_dir = \"{}\"\n[[process]]\nname = \"q\"\nbinary = \"{PEER}\"\nargs = [\"exit-after\", \"10\", \"0\"]\n",
            dir.path().join("run").display()
        ),
    );
    let out = launch(&bus, &file, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("removed the stale resources of 1 dead node(s)"),
        "{err}"
    );
}

#[test]
fn malformed_launch_files_name_the_file_and_the_field() {
    let bus = TestBus::new("lbad");
    for (file, needle) in [
        ("launch_unknown_key.toml", "unknown field `colour`"),
        ("launch_wrong_type.toml", ":7:"),
        ("launch_missing_binary.toml", "process[0].binary"),
        ("launch_negative_priority.toml", "process[0].rt.priority"),
        ("launch_after_cycle.toml", "cycle"),
    ] {
        let path = workspace_root().join("tests/data/bad").join(file);
        let out = launch(&bus, &path, &[]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{file}: {err}");
        assert!(err.contains(file) && err.contains(needle), "{file}: {err}");
        assert_eq!(err.lines().count(), 1, "one clear error: {err}");
    }
}

#[test]
fn print_systemd_writes_units_with_the_real_time_limits() {
    let out = output_ok(
        Command::new(workspace_bin("knead"))
            .args(["launch", "--print-systemd"])
            .arg(workspace_root().join("shared/launch/franka.toml"))
            .current_dir(workspace_root()),
    );
    let text = String::from_utf8_lossy(&out);
    for needle in [
        "# file: knead-franka.target",
        "# file: knead-franka-bridge.service",
        "LimitRTPRIO=90",
        "LimitMEMLOCK=infinity",
        "CPUAffinity=1",
        "Environment=\"KNEAD_RT_PRIORITY=90\"",
        // A process pinned whole (`cpus`, the camera service) is pinned by systemd too.
        "# file: knead-franka-camera.service",
        "Type=notify",
        "WatchdogSec=",
        "Restart=on-failure",
    ] {
        assert!(text.contains(needle), "missing {needle}:\n{text}");
    }
    let unit = |name: &str| {
        text.split("# file: ")
            .find(|u| u.starts_with(name))
            .unwrap_or_else(|| panic!("no {name}:\n{text}"))
            .to_string()
    };
    for name in [
        "knead-franka-camera.service",
        "knead-franka-estimator.service",
    ] {
        assert!(
            unit(name).lines().any(|l| l == "CPUAffinity=0"),
            "{name} not pinned to CPU 0:\n{}",
            unit(name)
        );
    }
    assert!(
        unit("knead-franka-bridge.service")
            .lines()
            .any(|l| l == "CPUAffinity=1"),
        "the bridge not on CPU 1"
    );
}

/// A process's `cpus` pins the whole process before its binary starts (what the Python
/// camera service needs: it reads no `KNEAD_RT_*`); an offline CPU is named, not ignored.
#[test]
fn process_cpus_pin_the_whole_process() {
    let bus = TestBus::new("lcpus");
    let dir = tempfile::tempdir().unwrap();
    let file = |cpu: usize| {
        write(
            dir.path(),
            &format!("cpus{cpu}.toml"),
            &format!(
                r#"[launch]
name = "t"
run_dir = "{run}"
[[process]]
name = "pinned"
binary = "/bin/sh"
args = ["-c", "grep Cpus_allowed_list /proc/self/status"]
cpus = [{cpu}]
"#,
                run = dir.path().join("run").display(),
            ),
        )
    };
    let out = launch(&bus, &file(0), &[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr
            .lines()
            .any(|l| l.starts_with("[pinned] Cpus_allowed_list:")
                && l.split_whitespace().last() == Some("0")),
        "{stderr}"
    );
    let out = launch(&bus, &file(1000), &[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains("pinned: cannot start ")
            && stderr.contains(" pinned to CPUs [1000] (`cpus`): Invalid argument"),
        "{stderr}"
    );
}
