//! `knead launch FILE --check`: a dry run that starts nothing and touches no robot. It checks
//! what a start would need — each binary, each input file an argument names (the scene
//! loaded, the camera extrinsics validated), the run folder's parent writable, the robot's
//! address well formed, the real-time limits — and prints one line per finding, each unmet
//! one saying what to do.

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

use super::file::LaunchFile;

/// Options whose value is an input file that must exist before a start.
pub(super) const INPUT_FILE_OPTIONS: [&str; 4] = ["--scene", "--extrinsics", "--config", "--lcs"];

/// One finding of the dry run.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    /// Met (true) or not.
    pub ok: bool,
    /// What was checked, and on failure what to do.
    pub text: String,
}

fn met(text: String) -> Finding {
    Finding { ok: true, text }
}

fn unmet(text: String) -> Finding {
    Finding { ok: false, text }
}

/// Checks the resolved set (`resolved[i]` = program and expanded arguments of process i).
pub fn check(
    file: &LaunchFile,
    resolved: &[(PathBuf, Vec<String>)],
    run_dir: &Path,
    rt: (Vec<String>, Vec<String>),
) -> Vec<Finding> {
    let mut out = Vec::new();
    for (p, (program, args)) in file.process.iter().zip(resolved) {
        let name = &p.name;
        out.push(binary(name, program));
        if program.file_name().is_some_and(|n| n == "knead-camera") {
            out.extend(camera_service(name, program, args));
        }
        if program.file_name().is_some_and(|n| n == "knead-gateway") && program.is_file() {
            out.push(gateway_config(name, program, args));
        }
        for (flag, value) in args.iter().zip(args.iter().skip(1)) {
            if INPUT_FILE_OPTIONS.contains(&flag.as_str()) {
                out.push(input_file(name, flag, Path::new(value)));
            }
            if let Some(path) = value.strip_prefix("playback:") {
                out.push(input_file(name, "--source playback:", Path::new(path)));
            }
            if flag == "--robot" {
                out.push(robot(name, value));
            }
        }
    }
    out.push(writable_parent(run_dir));
    let (facts, problems) = rt;
    for f in facts {
        out.push(met(format!("real-time: {f}")));
    }
    for p in problems {
        out.push(unmet(format!("real-time: {p}")));
    }
    out
}

fn binary(name: &str, program: &Path) -> Finding {
    match std::fs::metadata(program) {
        Ok(m) if m.is_file() && m.permissions().mode() & 0o111 != 0 => {
            met(format!("{name}: binary {}", program.display()))
        }
        Ok(_) => unmet(format!(
            "{name}: binary {} is not an executable file (chmod +x, or build it: cargo build --release)",
            program.display()
        )),
        Err(e) => unmet(format!(
            "{name}: binary {}: {e} (build it: cargo build --release)",
            program.display()
        )),
    }
}

/// The camera service is Python: its interpreter and packages, and, for a RealSense source,
/// the device (listed, not streamed).
fn camera_service(name: &str, program: &Path, args: &[String]) -> Vec<Finding> {
    let python = std::env::var_os("KNEAD_VENV_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            // <repo>/services/camera/knead-camera → <repo>/target/venv/bin/python, as the
            // wrapper finds it.
            program
                .ancestors()
                .nth(3)
                .unwrap_or(Path::new("."))
                .join("target/venv/bin/python")
        });
    let probe = "import pyrealsense2 as rs, numpy, iceoryx2\n\
                 print(rs.__version__)\n\
                 print(' '.join(d.get_info(rs.camera_info.serial_number) for d in rs.context().query_devices()))";
    let out = match std::process::Command::new(&python)
        .args(["-c", probe])
        .output()
    {
        Ok(o) => o,
        Err(e) => {
            return vec![unmet(format!(
                "{name}: Python {}: {e} (cargo xtask test creates target/venv, or set KNEAD_VENV_PYTHON)",
                python.display()
            ))];
        }
    };
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err.lines().last().unwrap_or("").trim().to_string();
        return vec![unmet(format!(
            "{name}: Python {} cannot import pyrealsense2, numpy and iceoryx2: {last} (cargo xtask test installs them; pyrealsense2 needs Debian's libusb-1.0-0)",
            python.display()
        ))];
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    let mut lines = stdout.lines();
    let version = lines.next().unwrap_or("?").trim().to_string();
    let serials: Vec<String> = lines
        .next()
        .unwrap_or("")
        .split_whitespace()
        .map(str::to_string)
        .collect();
    let mut found = vec![met(format!(
        "{name}: Python {} with pyrealsense2 {version}, numpy, iceoryx2",
        python.display()
    ))];
    let source = args
        .iter()
        .zip(args.iter().skip(1))
        .find(|(f, _)| *f == "--source")
        .map(|(_, v)| v.as_str())
        .unwrap_or("realsense");
    if let Some(rest) = source.strip_prefix("realsense") {
        let wanted = rest.strip_prefix(':');
        found.push(match (wanted, serials.is_empty()) {
            (_, true) => unmet(format!(
                "{name}: no RealSense connected (librealsense lists none: check the USB 3 cable and `lsusb`)"
            )),
            (Some(serial), false) if !serials.iter().any(|s| s == serial) => unmet(format!(
                "{name}: RealSense {serial} not connected (connected: {})",
                serials.join(", ")
            )),
            _ => met(format!(
                "{name}: RealSense connected: {} (listed, not streamed)",
                serials.join(", ")
            )),
        });
    }
    found
}

/// The gateway validates its own configuration (`--check`): services, addresses, timings.
fn gateway_config(name: &str, program: &Path, args: &[String]) -> Finding {
    let Some(config) = args
        .iter()
        .zip(args.iter().skip(1))
        .find(|(f, _)| *f == "--config")
        .map(|(_, v)| v)
    else {
        return unmet(format!("{name}: no --config FILE"));
    };
    match std::process::Command::new(program)
        .args(["--config", config, "--check"])
        .output()
    {
        Ok(o) if o.status.success() => met(format!("{name}: gateway config {config} is valid")),
        Ok(o) => unmet(format!(
            "{name}: {}",
            String::from_utf8_lossy(&o.stderr).trim()
        )),
        Err(e) => unmet(format!("{name}: {}: {e}", program.display())),
    }
}

fn input_file(name: &str, flag: &str, path: &Path) -> Finding {
    if !path.is_file() {
        let hint = if flag == "--extrinsics" {
            " (write it with `knead calibrate camera --out FILE`, or give --calibration FILE)"
        } else {
            ""
        };
        return unmet(format!(
            "{name}: {flag} {}: no such file{hint}",
            path.display()
        ));
    }
    match flag {
        "--scene" => match knead_model::load_scene(path) {
            Ok(_) => met(format!("{name}: scene {} loads", path.display())),
            Err(e) => unmet(format!("{name}: scene {e}")),
        },
        "--extrinsics" => match knead_perception::Extrinsics::load(path) {
            Ok(e) => {
                let t = e.pose.translation;
                let fit = e.fit.map_or("no fit figures".to_string(), |f| {
                    format!("{} positions, rms {:.2} mm", f.positions, f.rms_mm)
                });
                met(format!(
                    "{name}: extrinsics {}: camera at ({:.3}, {:.3}, {:.3}) m, {fit}{}",
                    path.display(),
                    t.x,
                    t.y,
                    t.z,
                    if e.serial.is_empty() {
                        String::new()
                    } else {
                        format!(", serial {}", e.serial)
                    }
                ))
            }
            Err(e) => unmet(format!("{name}: extrinsics {e}")),
        },
        _ => match std::fs::File::open(path) {
            Ok(_) => met(format!("{name}: {flag} {} readable", path.display())),
            Err(e) => unmet(format!("{name}: {flag} {}: {e}", path.display())),
        },
    }
}

fn robot(name: &str, url: &str) -> Finding {
    match url.strip_prefix("fci://") {
        Some(host)
            if !host.is_empty()
                && host
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || ".-:".contains(c)) =>
        {
            met(format!(
                "{name}: robot fci://{host} (not contacted: a dry run touches no robot)"
            ))
        }
        Some(_) => unmet(format!(
            "{name}: --robot {url}: expected fci://HOST (the arm's FCI address, e.g. fci://172.16.0.2)"
        )),
        None if url == "sim" => met(format!("{name}: robot: the simulator")),
        None => unmet(format!("{name}: --robot {url}: expected fci://HOST or sim")),
    }
}

fn writable_parent(run_dir: &Path) -> Finding {
    let mut dir = run_dir.parent().unwrap_or(Path::new("."));
    while !dir.exists() {
        match dir.parent() {
            Some(p) if !p.as_os_str().is_empty() => dir = p,
            _ => {
                dir = Path::new(".");
                break;
            }
        }
    }
    let c = std::ffi::CString::new(dir.as_os_str().as_encoded_bytes()).unwrap_or_default();
    // SAFETY: a valid NUL-terminated path.
    if unsafe { libc::access(c.as_ptr(), libc::W_OK) } == 0 {
        met(format!(
            "run folder {}: {} is writable",
            run_dir.display(),
            dir.display()
        ))
    } else {
        unmet(format!(
            "run folder {}: {} is not writable",
            run_dir.display(),
            dir.display()
        ))
    }
}
