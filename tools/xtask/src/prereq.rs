//! What a fresh machine lacks: Debian's libclang-dev (iceoryx2's bindgen) and the Python
//! venv under target/ with the packages the tests use.

use std::path::PathBuf;
use std::process::Command;

use crate::{Fail, run, workspace_root};

/// True when running as root (apt-get works without sudo).
fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

fn libclang_present() -> bool {
    dpkg_installed("libclang-dev") || std::env::var_os("LIBCLANG_PATH").is_some()
}

/// Installs Debian packages with apt-get as root, or says exactly what to run.
fn apt_install(packages: &[&str], why: &str) -> Result<(), Fail> {
    let list = packages.join(" ");
    if !is_root() {
        return Err(Fail(format!(
            "{why} needs Debian packages that are missing. Run:\n    sudo apt-get update && sudo apt-get install -y {list}\nthen run this command again."
        )));
    }
    eprintln!("xtask: installing {list} ({why})");
    run(Command::new("apt-get").arg("update").arg("-qq"))?;
    run(Command::new("apt-get")
        .args(["install", "-y", "-qq", "--no-install-recommends"])
        .args(packages)
        .env("DEBIAN_FRONTEND", "noninteractive"))
}

fn dpkg_installed(package: &str) -> bool {
    Command::new("dpkg-query")
        .args(["-W", "-f=${Status}", package])
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).contains("install ok installed"))
        .unwrap_or(false)
}

/// Debian's libusb (pyrealsense2 does not import without it: the camera service),
/// systemd-analyze (the test that verifies the exported units) and iproute2's `ip` (the
/// two-host test's network namespaces and veth pair).
pub fn ensure_system_packages() -> Result<(), Fail> {
    let mut missing = Vec::new();
    if !dpkg_installed("libusb-1.0-0") {
        missing.push("libusb-1.0-0");
    }
    let analyze = Command::new("systemd-analyze")
        .arg("--version")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !analyze {
        missing.push("systemd");
    }
    let ip = Command::new("ip")
        .arg("-V")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ip {
        missing.push("iproute2");
    }
    if missing.is_empty() {
        return Ok(());
    }
    apt_install(
        &missing,
        "the camera service (libusb), the systemd unit test and the two-host test (iproute2)",
    )
}

/// libclang for iceoryx2's bindgen.
pub fn ensure_libclang() -> Result<(), Fail> {
    if libclang_present() {
        return Ok(());
    }
    apt_install(&["libclang-dev"], "iceoryx2's bindgen (libclang)")
}

/// Cargo's target directory (`$CARGO_TARGET_DIR` or `target/`).
pub fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("target"))
}

/// The venv's Python; the tests find it through `KNEAD_VENV_PYTHON`.
pub fn venv_python() -> PathBuf {
    target_dir().join("venv/bin/python")
}

/// Creates target/venv and installs tools/xtask/requirements.txt when it changed.
pub fn ensure_venv() -> Result<(), Fail> {
    let root = workspace_root();
    let venv = target_dir().join("venv");
    let requirements = root.join("tools/xtask/requirements.txt");
    let wanted = std::fs::read_to_string(&requirements)
        .map_err(|e| Fail(format!("cannot read {}: {e}", requirements.display())))?;
    let stamp = venv.join(".knead-requirements");
    if venv_python().exists() && std::fs::read_to_string(&stamp).ok().as_deref() == Some(&wanted) {
        return Ok(());
    }
    let python = find_python()?;
    if !venv_python().exists() {
        eprintln!("xtask: creating {}", venv.display());
        if run(Command::new(&python).args(["-m", "venv"]).arg(&venv)).is_err() {
            apt_install(&["python3-venv"], "the Python test venv")?;
            run(Command::new(&python).args(["-m", "venv"]).arg(&venv))?;
        }
    }
    eprintln!(
        "xtask: installing Python test packages into {}",
        venv.display()
    );
    run(Command::new(venv_python())
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "-r",
        ])
        .arg(&requirements))?;
    std::fs::write(&stamp, wanted)
        .map_err(|e| Fail(format!("cannot write {}: {e}", stamp.display())))?;
    Ok(())
}

fn find_python() -> Result<PathBuf, Fail> {
    for candidate in ["python3", "python"] {
        if Command::new(candidate)
            .arg("--version")
            .output()
            .map(|o| o.status.success())
            .unwrap_or(false)
        {
            return Ok(PathBuf::from(candidate));
        }
    }
    apt_install(&["python3", "python3-venv"], "the Python test venv")?;
    Ok(PathBuf::from("python3"))
}

/// True when `cargo nextest` is installed.
pub fn has_nextest() -> bool {
    Command::new("cargo")
        .args(["nextest", "--version"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// target/franka-sim/fr3.xml (and its meshes), the FR3 model franka-sim loads offline; the
/// tests find it through `KNEAD_FR3_MJCF`.
pub fn ensure_fr3_mjcf() -> Result<PathBuf, Fail> {
    let dir = target_dir().join("franka-sim");
    let xml = dir.join("fr3.xml");
    if xml.exists() {
        return Ok(xml);
    }
    eprintln!(
        "xtask: unpacking the FR3 MJCF for franka-sim into {}",
        dir.display()
    );
    run(Command::new(venv_python())
        .arg(workspace_root().join("tools/xtask/fr3_assets.py"))
        .arg(&dir))?;
    Ok(xml)
}

/// A venv at target/drake-venv with PyPI drake 1.51.1, for `knead bench lcp --vs drake`.
pub fn ensure_drake_venv() -> Result<PathBuf, Fail> {
    ensure_peer_venv("drake-venv", &["drake==1.51.1", "numpy"], "about 300 MB")
}

/// A venv at target/taichi-venv with PyPI taichi 1.7.4, for `knead bench mpm --vs taichi`.
pub fn ensure_taichi_venv() -> Result<PathBuf, Fail> {
    ensure_peer_venv("taichi-venv", &["taichi==1.7.4", "numpy"], "about 100 MB")
}

/// A venv under target/ with `packages` (a benchmark peer), made once; returns its Python.
fn ensure_peer_venv(name: &str, packages: &[&str], size: &str) -> Result<PathBuf, Fail> {
    let venv = target_dir().join(name);
    let python = venv.join("bin/python");
    let stamp = venv.join(".knead-peer");
    let wanted = packages.join("\n") + "\n";
    if python.exists() && std::fs::read_to_string(&stamp).is_ok_and(|s| s == wanted) {
        return Ok(python);
    }
    eprintln!(
        "xtask: creating {} with {} ({size})",
        venv.display(),
        packages.join(", ")
    );
    if !python.exists() {
        run(Command::new(find_python()?).args(["-m", "venv"]).arg(&venv))?;
    }
    run(Command::new(&python)
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
        ])
        .args(packages))?;
    std::fs::write(&stamp, wanted)
        .map_err(|e| Fail(format!("cannot write {}: {e}", stamp.display())))?;
    Ok(python)
}
