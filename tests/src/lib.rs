//! Helpers for the integration tests: locating the workspace's binaries and the xtask venv,
//! unique bus prefixes, child processes that are killed when a test fails.

use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// A bus prefix unique to this test process and `name`.
pub fn unique_prefix(name: &str) -> String {
    format!("kt{}_{name}_", std::process::id())
}

/// A private bus for one test: a unique prefix whose iceoryx2 resources (including those a
/// `kill -9`ed child left behind) are removed when the test ends.
pub struct TestBus {
    /// The prefix (`KNEAD_BUS_PREFIX` of the test's children).
    pub prefix: String,
}

impl TestBus {
    /// A fresh bus named after the test.
    pub fn new(name: &str) -> TestBus {
        TestBus {
            prefix: unique_prefix(name),
        }
    }
}

impl Drop for TestBus {
    fn drop(&mut self) {
        knead_bus::remove_bus_resources(&self.prefix);
    }
}

/// `target/<profile>/` of the running test binary.
pub fn target_profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("current exe");
    let deps = exe.parent().expect("deps dir");
    deps.parent().expect("profile dir").to_path_buf()
}

/// Runs `cmd` to its end, asserts that it succeeded (its stderr in the message) and returns
/// its stdout.
pub fn output_ok(cmd: &mut Command) -> Vec<u8> {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

/// Runs `knead ARGS…`, asserts that it succeeded (its stderr in the message) and returns its
/// stdout.
pub fn knead_ok<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Vec<u8> {
    output_ok(Command::new(workspace_bin("knead")).args(args))
}

/// A workspace binary (`knead`, `knead-recorder`) built beside the tests.
pub fn workspace_bin(name: &str) -> PathBuf {
    let path = target_profile_dir().join(name);
    assert!(
        path.exists(),
        "{} is not built: run `cargo xtask test` (or `cargo build --workspace --bins` first)",
        path.display()
    );
    path
}

/// The workspace root.
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("root")
        .to_path_buf()
}

/// The Python of the xtask venv (`$KNEAD_VENV_PYTHON`, set by `cargo xtask`, else
/// `target/venv`).
pub fn venv_python() -> PathBuf {
    let python = std::env::var_os("KNEAD_VENV_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            let target = target_profile_dir().parent().expect("target").to_path_buf();
            target.join("venv/bin/python")
        });
    assert!(
        python.exists(),
        "{} is missing: `cargo xtask test` creates the venv with the Python test peers",
        python.display()
    );
    python
}

/// A child process killed (SIGKILL) on drop unless waited for.
pub struct Guarded(pub Child);

impl Guarded {
    /// Spawns `cmd`.
    pub fn spawn(cmd: &mut Command) -> Guarded {
        Guarded(
            cmd.spawn()
                .unwrap_or_else(|e| panic!("cannot start {cmd:?}: {e}")),
        )
    }

    /// Reads one line of the child's piped stdout (e.g. its `ready`).
    pub fn stdout_line(&mut self) -> String {
        use std::io::BufRead;
        let stdout = self.0.stdout.take().expect("stdout is piped");
        let mut reader = std::io::BufReader::new(stdout);
        let mut line = String::new();
        reader.read_line(&mut line).expect("read child stdout");
        self.0.stdout = Some(reader.into_inner());
        line.trim().to_string()
    }

    /// Reads the child's piped stderr until a line contains `word` (e.g. its `ready`), then
    /// drains the rest on a thread so the child never blocks on a full pipe. False if stderr
    /// closed first.
    pub fn await_stderr(&mut self, word: &str) -> bool {
        use std::io::BufRead;
        let stderr = self.0.stderr.take().expect("stderr is piped");
        let mut lines = std::io::BufReader::new(stderr).lines();
        let seen = lines
            .by_ref()
            .map_while(Result::ok)
            .any(|l| l.contains(word));
        std::thread::spawn(move || lines.for_each(drop));
        seen
    }

    /// Sends `signal`.
    pub fn signal(&self, signal: i32) {
        // SAFETY: a signal to our own child.
        unsafe { libc::kill(self.0.id() as i32, signal) };
    }

    /// Waits up to `timeout` for the exit status.
    pub fn wait_timeout(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let start = Instant::now();
        while start.elapsed() < timeout {
            if let Some(status) = self.0.try_wait().expect("try_wait") {
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        None
    }
}

impl Drop for Guarded {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// Polls `cond` every 5 ms until it holds or `timeout` passes.
pub fn wait_until(timeout: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if cond() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    cond()
}

/// The shallowest subscriber buffer of any block service: a test that publishes no more than
/// this many samples per kind between drains cannot lose one to overwriting, however late a
/// loaded machine schedules the subscriber.
pub fn shallowest_buffer() -> usize {
    knead_blocks::BlockKind::ALL
        .iter()
        .map(|k| k.qos().buffer)
        .min()
        .expect("at least one block kind")
}

/// Runs `knead launch LAUNCH --duration {seconds}s --json` on `bus` and asserts it ended
/// cleanly; the summary.json it wrote into `run_dir` (the launch file's run folder).
pub fn launch_summary(
    launch: &Path,
    run_dir: &Path,
    seconds: f64,
    bus: &TestBus,
) -> serde_json::Value {
    let out = Command::new(workspace_bin("knead"))
        .arg("launch")
        .arg(launch)
        .args(["--duration", &format!("{seconds}s"), "--json"])
        .env(knead_bus::PREFIX_ENV, &bus.prefix)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}: launch failed:\n{}\n{}",
        launch.display(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let path = run_dir.join("summary.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// The simulated process set of `shared/launch/sim-lockstep.toml` (recorder, estimator, lockstep
/// planner, bridge, lockstep sim) as a launch file for the tests, every binary by absolute
/// path. The policy fields are TOML lines added to that process's table (a restart policy,
/// `required = …`); the recorder's arguments are the body of its `args` array.
pub struct SimSet<'a> {
    /// `[launch] name`.
    pub name: &'a str,
    /// The scene file.
    pub scene: &'a Path,
    /// `[launch] run_dir`.
    pub run_dir: &'a Path,
    /// The recorder's `args` (TOML array body; `{run_dir}`, `{scene}`, `{restart}` expand).
    pub recorder_args: &'a str,
    /// Extra TOML lines of each process's table.
    pub recorder_policy: &'a str,
    /// See `recorder_policy`.
    pub planner_policy: &'a str,
    /// See `recorder_policy`.
    pub bridge_policy: &'a str,
    /// See `recorder_policy`.
    pub sim_policy: &'a str,
    /// The sim's wall-clock budget per lockstep wait.
    pub sim_lockstep_timeout_ms: u64,
}

impl SimSet<'_> {
    /// Writes the launch file to `path` and returns it.
    pub fn write(&self, path: &Path) -> PathBuf {
        let bin = |n: &str| workspace_bin(n).display().to_string();
        let text = format!(
            r#"[launch]
name = "{name}"
scene = "{scene}"
run_dir = "{run}"
stop_first = ["bridge"]
stop_last = ["recorder"]

[[process]]
name = "recorder"
binary = "{recorder}"
args = [{recorder_args}]
{recorder_policy}

[[process]]
name = "estimator"
binary = "{estimator}"
args = ["--scene", "{{scene}}"]
after = ["recorder"]
ready_services = ["estimate/deformable"]

[[process]]
name = "planner"
binary = "{planner}"
args = ["--scene", "{{scene}}", "--lockstep"]
after = ["recorder"]
ready_services = ["plan"]
{planner_policy}

[[process]]
name = "bridge"
binary = "{bridge}"
args = ["--scene", "{{scene}}"]
after = ["recorder"]
ready_services = ["robot/command"]
{bridge_policy}

[[process]]
name = "sim"
binary = "{sim}"
args = ["--scene", "{{scene}}", "--lockstep", "--lockstep-timeout-ms", "{timeout}"]
after = ["estimator", "planner", "bridge"]
ready_services = ["robot/state"]
{sim_policy}
"#,
            name = self.name,
            scene = self.scene.display(),
            run = self.run_dir.display(),
            recorder = bin("knead-recorder"),
            estimator = bin("knead-estimator"),
            planner = bin("knead-planner"),
            bridge = bin("knead-bridge"),
            sim = bin("knead-sim"),
            recorder_args = self.recorder_args,
            recorder_policy = self.recorder_policy,
            planner_policy = self.planner_policy,
            bridge_policy = self.bridge_policy,
            sim_policy = self.sim_policy,
            timeout = self.sim_lockstep_timeout_ms,
        );
        std::fs::write(path, text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        path.to_path_buf()
    }
}

/// The largest complementarity violation max_j |min(λ_j, w_j)| of the first stage among the
/// plans in a run's MCAP, and how many plans it read. Every test that starts the planner
/// checks it against [`PLAN_VIOLATION_BOUND`]: a plan whose contact forces and gaps are not
/// complementary would command a force through empty space or a gap through contact.
pub fn plan_violation(mcap: &Path) -> (f64, usize) {
    let mut worst = 0.0f64;
    let mut non_finite = false;
    let mut count = 0;
    knead_log::read_blocks(mcap, |s| {
        if s.kind == knead_blocks::BlockKind::Plan
            && let Some(p) = knead_blocks::from_bytes::<knead_blocks::Plan>(s.body)
        {
            count += 1;
            non_finite |= !p.complementarity_violation.is_finite();
            worst = worst.max(p.complementarity_violation);
        }
    })
    .unwrap_or_else(|e| panic!("{}: {e}", mcap.display()));
    // Any NaN or infinity among the plans fails the bound (f64::max would skip a NaN).
    (if non_finite { f64::NAN } else { worst }, count)
}

/// The bound on [`plan_violation`], in the LCS's own units (impulses in N·s, gaps in m and
/// sliding rows in m/s). C3+ publishes the ADMM's z, whose complementarity is only as good as
/// its few iterations (`planner.admm_iter`) make it: measured at most 0.034 on the bad-input
/// estimates and 0.117 over a 10 s push. The bound catches an ADMM that drifts or diverges
/// (and NaN), not the last digits of convergence.
pub const PLAN_VIOLATION_BOUND: f64 = 0.5;

/// Asserts every plan in `mcap` within [`PLAN_VIOLATION_BOUND`], and that there were plans.
pub fn assert_plans_complementary(mcap: &Path) {
    let (worst, count) = plan_violation(mcap);
    eprintln!(
        "{}: {count} plans, largest complementarity violation {worst:e}",
        mcap.display()
    );
    assert!(count > 0, "{}: no plan", mcap.display());
    assert!(
        worst <= PLAN_VIOLATION_BOUND, // false for NaN
        "{}: a plan's complementarity violation is {worst:e} (bound {PLAN_VIOLATION_BOUND:e})",
        mcap.display()
    );
}

/// A camera with only a pose (a small noiseless image): at `position`, looking at `look_at`,
/// with [`knead_perception::DepthCamera`]'s frame convention. Its `pose()` is what a scene's
/// camera reports; `with_pose_error(..).actual_pose()` where a miscalibrated one really is.
pub fn camera_at(position: [f64; 3], look_at: [f64; 3]) -> knead_perception::DepthCamera {
    knead_perception::DepthCamera::new(knead_perception::CameraSettings {
        position,
        look_at,
        width: 64,
        height: 48,
        fov_y_deg: 45.0,
        noise_sigma: 0.0,
        dropout: 0.0,
        outlier_fraction: 0.0,
        splat_radius: 0.005,
        seed: 1,
    })
    .expect("a valid camera pose")
}

/// The text of `shared/launch/<file>` with its run folder at `run_dir` and its scene by
/// absolute path, for a test to adapt and run.
pub fn shipped_launch(file: &str, run_dir: &Path) -> String {
    let root = workspace_root();
    let path = root.join("shared/launch").join(file);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    for needle in [
        "run_dir = \"runs/{stamp}\"",
        "scene = \"shared/scenes/flatten.toml\"",
    ] {
        assert!(text.contains(needle), "{file}: `{needle}` not found");
    }
    text.replace(
        "run_dir = \"runs/{stamp}\"",
        &format!("run_dir = \"{}\"", run_dir.display()),
    )
    .replace(
        "scene = \"shared/scenes/flatten.toml\"",
        &format!(
            "scene = \"{}\"",
            root.join("shared/scenes/flatten.toml").display()
        ),
    )
}
