//! The hardware set without the hardware: `knead launch shared/launch/franka.toml --check`
//! names every unmet requirement and passes once they are met; `--print-systemd` writes units
//! that `systemd-analyze verify` accepts without a word, whose paths all exist from their
//! working directory, and whose run unit makes a fresh run folder at every start.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use knead_tests::{workspace_bin, workspace_root};

fn knead(args: &[&str]) -> Output {
    Command::new(workspace_bin("knead"))
        .args(args)
        .current_dir(workspace_root())
        .output()
        .unwrap()
}

fn text(out: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A valid extrinsics file (the default scene's camera, as `knead calibrate camera` writes).
fn extrinsics(dir: &Path) -> PathBuf {
    let cam = knead_tests::camera_at([0.22, -0.18, 0.30], [0.0, 0.0, 0.02]);
    let e = knead_perception::Extrinsics {
        serial: String::new(),
        pose: knead_perception::CameraPose::from_xyz_quat(&cam.pose()),
        fit: Some(knead_perception::FitSummary {
            positions: 10,
            rms_mm: 0.07,
            max_mm: 0.16,
        }),
    };
    let path = dir.join("camera.toml");
    std::fs::write(&path, e.to_toml()).unwrap();
    path
}

#[test]
fn check_names_each_unmet_requirement_of_the_franka_set() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("none/camera.toml");
    let out = knead(&[
        "launch",
        "shared/launch/franka.toml",
        "--check",
        "--calibration",
        missing.to_str().unwrap(),
    ]);
    let (stdout, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(1), "{stdout}{stderr}");
    for process in ["recorder", "bridge", "camera", "estimator", "planner"] {
        assert!(
            stdout.contains(&format!("ok   {process}: binary /")),
            "{process}:\n{stdout}"
        );
    }
    for needle in [
        "ok   recorder: scene shared/scenes/flatten.toml loads",
        "ok   bridge: robot fci://172.16.0.2 (not contacted",
        &format!(
            "FAIL camera: --extrinsics {}: no such file (write it with `knead calibrate camera",
            missing.display()
        ),
        "ok   run folder runs/",
        "ok   camera: Python ",
        "FAIL camera: no RealSense connected",
        "real-time: kernel:",
        "checks unmet",
    ] {
        assert!(stdout.contains(needle), "missing `{needle}`:\n{stdout}");
    }
    // A malformed calibration names its file and field.
    let bad = dir.path().join("bad.toml");
    std::fs::write(
        &bad,
        "[extrinsics]\ntranslation = [0.0, 0.0, 0.0]\nrotation = [[1.0,0.2,0.0],[0.0,1.0,0.0],[0.0,0.0,1.0]]\n",
    )
    .unwrap();
    let out = knead(&[
        "launch",
        "shared/launch/franka.toml",
        "--check",
        "--calibration",
        bad.to_str().unwrap(),
    ]);
    let (stdout, _) = text(&out);
    assert!(
        stdout.contains(&format!(
            "FAIL camera: extrinsics {}: extrinsics.rotation: expected a rotation",
            bad.display()
        )),
        "{stdout}"
    );
}

#[test]
fn check_passes_once_every_requirement_is_met() {
    // The franka set without its real-time settings (this machine cannot give them), with a
    // calibration: nothing is left unmet, and nothing was started.
    let dir = tempfile::tempdir().unwrap();
    let cal = extrinsics(dir.path());
    let root = workspace_root();
    let franka = std::fs::read_to_string(root.join("shared/launch/franka.toml")).unwrap();
    // … and the software device in place of the RealSense, which this machine lacks.
    let relaxed: String = franka
        .lines()
        .filter(|l| !l.starts_with("rt = "))
        .collect::<Vec<_>>()
        .join("\n")
        .replace("\"--source\", \"realsense\"", "\"--source\", \"software\"");
    assert!(relaxed.contains("\"--source\", \"software\""));
    let file = dir.path().join("franka-no-rt.toml");
    std::fs::write(&file, relaxed).unwrap();
    let out = knead(&[
        "launch",
        file.to_str().unwrap(),
        "--check",
        "--calibration",
        cal.to_str().unwrap(),
    ]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stdout}{stderr}");
    assert!(stdout.contains("ready to start"), "{stdout}");
    assert!(!stdout.contains("FAIL"), "{stdout}");
    assert!(
        stdout.contains(&format!(
            "ok   camera: extrinsics {}: camera at (0.220, -0.180, 0.300) m, 10 positions",
            cal.display()
        )),
        "{stdout}"
    );
}

/// `--require-rt` refuses before it starts anything and names every setting that cannot
/// take effect; `--check` lists the same. CPUs no machine has make the unmet lines the same
/// on every machine.
#[test]
fn require_rt_names_each_unmet_setting_and_starts_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let franka =
        std::fs::read_to_string(workspace_root().join("shared/launch/franka.toml")).unwrap();
    let far = franka
        .replace(
            "rt = { priority = 90, thread = \"bridge-loop\", cpus = [1]",
            "rt = { priority = 90, thread = \"bridge-loop\", cpus = [4000]",
        )
        .replace(
            "rt = { thread = \"planner\", cpus = [2, 3] }",
            "rt = { thread = \"planner\", cpus = [4001, 4002] }",
        );
    // … and the recorder, pinned whole, onto one no machine has either.
    let far = far.replacen("\ncpus = [0]\n", "\ncpus = [1000]\n", 1);
    assert!(
        far.contains("[4000]") && far.contains("[4001, 4002]") && far.contains("[1000]"),
        "{far}"
    );
    let file = dir.path().join("franka-far.toml");
    std::fs::write(&file, far).unwrap();
    let runs = dir.path().join("runs");
    let run_dir = format!("run_dir = \"{}/{{stamp}}\"", runs.display());
    let text_ = std::fs::read_to_string(&file)
        .unwrap()
        .replace("run_dir = \"runs/{stamp}\"", &run_dir);
    assert!(text_.contains(&run_dir));
    std::fs::write(&file, text_).unwrap();
    let offline = "CPUs 1000, 4000, 4001, 4002 are not online (online: ";
    let isolated =
        "bridge: CPU 4000 is not isolated: add `isolcpus=4000 nohz_full=4000 rcu_nocbs=4000`";

    let out = knead(&["launch", file.to_str().unwrap(), "--require-rt"]);
    let (stdout, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(2), "{stdout}{stderr}");
    for needle in ["--require-rt: ", offline, isolated] {
        assert!(stderr.contains(needle), "missing `{needle}`:\n{stderr}");
    }
    assert!(
        !stderr.contains("knead launch: started"),
        "a process started:\n{stderr}"
    );
    assert!(!runs.exists(), "a run folder was made");

    let out = knead(&["launch", file.to_str().unwrap(), "--check"]);
    let (stdout, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(1), "{stdout}{stderr}");
    for needle in [offline, isolated] {
        assert!(
            stdout.contains(&format!("FAIL real-time: {needle}")),
            "missing `FAIL real-time: {needle}`:\n{stdout}"
        );
    }
}

/// The units of one export, by file name.
fn units(launch: &str, calibration: &Path) -> BTreeMap<String, String> {
    let out = knead(&[
        "launch",
        launch,
        "--print-systemd",
        "--calibration",
        calibration.to_str().unwrap(),
    ]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(!stderr.contains("warning"), "{stderr}");
    let mut files = BTreeMap::new();
    let mut name = None;
    for line in stdout.lines() {
        if let Some(n) = line.strip_prefix("# file: ") {
            name = Some(n.to_string());
            files.insert(n.to_string(), String::new());
        } else if let Some(n) = &name {
            let body = files.get_mut(n).unwrap();
            body.push_str(line);
            body.push('\n');
        }
    }
    files
}

fn key<'a>(unit: &'a str, k: &str) -> Option<&'a str> {
    unit.lines().find_map(|l| l.strip_prefix(&format!("{k}=")))
}

/// systemd's own unescaping of `$$` and `%%`, enough for the run unit's command.
fn unescape(s: &str) -> String {
    s.replace("$$", "$").replace("%%", "%")
}

#[test]
fn exported_units_verify_clean_and_every_path_exists_from_their_working_directory() {
    let analyze = Command::new("systemd-analyze").arg("--version").output();
    assert!(
        analyze.is_ok_and(|o| o.status.success()),
        "systemd-analyze is missing: `cargo xtask test` installs it (Debian package systemd)"
    );
    let dir = tempfile::tempdir().unwrap();
    let cal = extrinsics(dir.path());
    for launch in ["shared/launch/franka.toml", "shared/launch/sim.toml"] {
        let units = units(launch, &cal);
        let set = if launch.contains("franka") {
            "franka"
        } else {
            "sim"
        };
        let out_dir = dir.path().join(set);
        std::fs::create_dir_all(&out_dir).unwrap();
        let mut paths = Vec::new();
        for (name, body) in &units {
            let p = out_dir.join(name);
            std::fs::write(&p, body).unwrap();
            paths.push(p);
        }
        assert!(units.contains_key(&format!("knead-{set}-run.service")));
        let verify = Command::new("systemd-analyze")
            .arg("verify")
            .args(&paths)
            .output()
            .unwrap();
        let (vout, verr) = text(&verify);
        assert!(verify.status.success(), "{launch}: {vout}{verr}");
        assert_eq!(
            verr.trim(),
            "",
            "{launch}: systemd-analyze verify is not clean"
        );

        // Every path a unit names exists from its working directory; the run folder's
        // files are made at start, so their folder is checked after the run unit ran.
        let run_unit = &units[&format!("knead-{set}-run.service")];
        let work = PathBuf::from(key(run_unit, "WorkingDirectory").unwrap());
        assert!(work.is_absolute() && work.join("shared/launch").is_dir());
        let mut in_run_dir = Vec::new();
        for (name, body) in units.iter().filter(|(n, _)| n.ends_with(".service")) {
            let wd = key(body, "WorkingDirectory").unwrap_or_else(|| panic!("{name}: none"));
            assert_eq!(Path::new(wd), work, "{name}");
            let exec = key(body, "ExecStart").unwrap();
            if name.ends_with("-run.service") {
                continue;
            }
            // Paths: tokens with a slash that are not URLs (the robot's fci://HOST).
            for token in exec
                .split_whitespace()
                .filter(|t| t.contains('/') && !t.contains("://"))
            {
                let token = token.trim_matches('"');
                if token.starts_with("runs/latest/") {
                    in_run_dir.push(token.to_string());
                    continue;
                }
                let resolved = Path::new(wd).join(token);
                assert!(
                    resolved.exists(),
                    "{name}: {token} does not exist from {wd}"
                );
            }
        }
        assert!(
            !in_run_dir.is_empty(),
            "{launch}: the recorder writes into the run folder"
        );
        assert!(
            !units.values().any(|u| u.contains("runs/20")),
            "{launch}: a run folder was fixed at export time"
        );

        // The run unit's command, twice in a scratch directory: two fresh folders, the link
        // at the second, and the run folder's files have their folder.
        // systemd expands `%Y` and `$d` itself: the shell must get them escaped as `%%`, `$$`.
        let raw = key(run_unit, "ExecStart").unwrap();
        assert!(
            raw.contains("%%Y%%m%%d") && raw.contains("$$(mktemp"),
            "{raw}"
        );
        // Every process waits for its run folder.
        for (name, body) in units
            .iter()
            .filter(|(n, _)| n.ends_with(".service") && !n.ends_with("-run.service"))
        {
            let run = format!("knead-{set}-run.service");
            for k in ["After", "Requires"] {
                assert!(
                    key(body, k).is_some_and(|v| v.split(' ').any(|u| u == run)),
                    "{name}: {k}= lacks {run}"
                );
            }
        }
        let exec = unescape(raw);
        let script = exec
            .strip_prefix("/bin/sh -c '")
            .and_then(|s| s.strip_suffix('\''))
            .expect("a /bin/sh -c command");
        let scratch = dir.path().join(format!("{set}-start"));
        std::fs::create_dir_all(&scratch).unwrap();
        for _ in 0..2 {
            let st = Command::new("/bin/sh")
                .args(["-c", script])
                .current_dir(&scratch)
                .status()
                .unwrap();
            assert!(st.success());
        }
        let mut made: Vec<String> = std::fs::read_dir(scratch.join("runs"))
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n != "latest")
            .collect();
        made.sort();
        assert_eq!(made.len(), 2, "{made:?}");
        let latest = std::fs::read_link(scratch.join("runs/latest")).unwrap();
        assert!(
            made.contains(&latest.display().to_string()),
            "{latest:?} {made:?}"
        );
        for f in &in_run_dir {
            assert!(
                scratch.join(f).parent().unwrap().is_dir(),
                "{f} has no folder after a start"
            );
        }
    }
}
