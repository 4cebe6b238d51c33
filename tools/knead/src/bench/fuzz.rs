//! `knead bench fuzz --seconds S [--target T] [--json]`: mutation fuzzing of every parser a
//! user's file reaches — scene TOML, launch TOML, LCS problem JSON, Siconos `.dat`, and the
//! MCAP reading path of `knead log` (check, recover, block reader). Seeds are the shipped
//! files; mutations flip, insert, delete and duplicate bytes, truncate, and splice in
//! troublesome tokens (NaN, inf, 1e309, -1, huge counts, unbalanced brackets). A panic is a
//! crash: counted, deduplicated by message, and the input saved under
//! target/fuzz-crashes/ for a regression test. A scene the loader accepts is also built into
//! the sim's world in a forked child limited to [`SCENE_MEMORY_BOUND`] of address space: an
//! accepted scene that asks for more memory is a crash too. Not part of the test suite.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

/// The fuzzed parsers.
pub const TARGETS: [&str; 5] = ["scene", "launch", "lcs", "dat", "mcap"];

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const TOKENS: [&[u8]; 14] = [
    b"nan",
    b"NaN",
    b"inf",
    b"-inf",
    b"1e309",
    b"-1",
    b"0",
    b"1e9",
    b"18446744073709551616",
    b"[[[[",
    b"]]",
    b"\"",
    b"{",
    b"\n[process]\n",
];

fn mutate(seed: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut v = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        let len = v.len();
        match rng.below(7) {
            0 if len > 0 => {
                let i = rng.below(len);
                v[i] ^= 1 << rng.below(8);
            }
            1 => {
                let i = rng.below(len + 1);
                v.insert(i, rng.next() as u8);
            }
            2 if len > 0 => {
                let i = rng.below(len);
                let n = rng.below(16).min(len - i);
                v.drain(i..i + n);
            }
            3 if len > 0 => v.truncate(rng.below(len)),
            4 => {
                let t = TOKENS[rng.below(TOKENS.len())];
                let i = rng.below(len + 1);
                v.splice(i..i, t.iter().copied());
            }
            5 if len > 1 => {
                let i = rng.below(len);
                let n = rng.below(64).min(len - i);
                let chunk = v[i..i + n].to_vec();
                let at = rng.below(v.len() + 1);
                v.splice(at..at, chunk);
            }
            _ if len > 0 => {
                // Replace a run of digits with a token.
                let i = rng.below(len);
                if let Some(start) = (i..len).find(|&j| v[j].is_ascii_digit()) {
                    let end = (start..len)
                        .find(|&j| !(v[j].is_ascii_digit() || v[j] == b'.'))
                        .unwrap_or(len);
                    let t = TOKENS[rng.below(9)];
                    v.splice(start..end, t.iter().copied());
                }
            }
            _ => {}
        }
    }
    v
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn files(dir: &Path, ext: &str) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let p = e.path();
            if p.extension().and_then(|x| x.to_str()) == Some(ext)
                && let Ok(b) = std::fs::read(&p)
            {
                out.push(b);
            }
        }
    }
    out
}

/// A small complete recording to mutate.
fn mcap_seed(dir: &Path) -> Result<Vec<u8>, String> {
    use knead_blocks::{BlockKind, RobotState, as_bytes, boxed_zeroed};
    let path = dir.join("seed.mcap");
    let mut w = knead_log::LogWriter::create(
        &path,
        &knead_log::RunMetadata::default(),
        &knead_log::LogWriterOptions {
            chunk_size: 4096,
            ..Default::default()
        },
    )
    .map_err(|e| e.to_string())?;
    for k in 1..=40u64 {
        let mut s = boxed_zeroed::<RobotState>();
        s.header.seq = k;
        s.header.stamp_ns = k * 1_000_000;
        s.ee_orientation = [0.0, 0.0, 0.0, 1.0];
        w.write_block(BlockKind::RobotState, as_bytes(&*s), k * 1_000_000)
            .map_err(|e| e.to_string())?;
    }
    w.finish().map_err(|e| e.to_string())?;
    std::fs::read(&path).map_err(|e| e.to_string())
}

/// Address space a scene the loader accepted may take to build its simulated world
/// (particles, grid, camera): the memory bound the scene validation promises.
pub const SCENE_MEMORY_BOUND: u64 = 1 << 30;

/// Builds the sim world of an accepted `scene` in a forked child whose address space may
/// grow by at most [`SCENE_MEMORY_BOUND`] (RLIMIT_AS): an allocation past it aborts the
/// child, never the fuzzer. Err names what happened: the bound broken, or a panic.
fn builds_within_memory(scene: &knead_model::Scene) -> Result<(), String> {
    let vsize = std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        // SAFETY: sysconf has no preconditions.
        .map_or(0, |pages| {
            pages * unsafe { libc::sysconf(libc::_SC_PAGESIZE) }.max(4096) as u64
        });
    // SAFETY: the child only sets a limit, builds the world on its one thread and exits with
    // _exit (no destructors, no shared state written back).
    let pid = unsafe { libc::fork() };
    if pid < 0 {
        return Err("fork failed".into());
    }
    if pid == 0 {
        let limit = libc::rlimit {
            rlim_cur: vsize + SCENE_MEMORY_BOUND,
            rlim_max: vsize + SCENE_MEMORY_BOUND,
        };
        // SAFETY: plain syscalls in the child; its allocator's abort message goes nowhere
        // (the parent reports it, once per distinct failure).
        unsafe {
            libc::setrlimit(libc::RLIMIT_AS, &limit);
            let null = libc::open(c"/dev/null".as_ptr(), libc::O_WRONLY);
            if null >= 0 {
                libc::dup2(null, 2);
            }
        }
        // An Err (a scene the sim refuses) is fine; a panic or an abort is not.
        let ok = catch_unwind(AssertUnwindSafe(|| {
            let _ = knead_sim::SimWorld::new(scene, knead_sim::Preset::Default, Some(1));
        }))
        .is_ok();
        // SAFETY: ends the child without running the parent's destructors.
        unsafe { libc::_exit(if ok { 0 } else { 3 }) };
    }
    let mut status = 0;
    loop {
        // SAFETY: waits for our own child.
        let r = unsafe { libc::waitpid(pid, &mut status, 0) };
        if r == pid {
            break;
        }
        if r < 0 && std::io::Error::last_os_error().kind() != std::io::ErrorKind::Interrupted {
            return Err(format!("waitpid: {}", std::io::Error::last_os_error()));
        }
    }
    if libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0 {
        Ok(())
    } else if libc::WIFEXITED(status) {
        Err("knead-sim's world of an accepted scene panicked".into())
    } else {
        Err(format!(
            "an accepted scene's sim world took more than {} MB (signal {})",
            SCENE_MEMORY_BOUND >> 20,
            libc::WTERMSIG(status)
        ))
    }
}

/// Runs one input through a target; Err(message) on panic.
fn exercise(target: &str, input: &[u8], scratch: &Path) -> Result<(), String> {
    let path = scratch.join(format!("input.{target}"));
    let text = String::from_utf8_lossy(input);
    let r = catch_unwind(AssertUnwindSafe(|| match target {
        "scene" => {
            if let Ok(scene) = knead_model::parse_scene(&text, &path)
                && let Err(e) = builds_within_memory(&scene)
            {
                panic!("{e}");
            }
        }
        "launch" => {
            let _ = crate::launch::file::parse(&text, &path, |_| Some(PathBuf::from("/bin/true")));
        }
        "lcs" => {
            let _ = knead_c3::problem::parse_problem(&text, &path);
        }
        "dat" => {
            let _ = knead_lcp::parse_dat(&text, &path);
        }
        _ => {
            if std::fs::write(&path, input).is_ok() {
                let _ = knead_log::check(&path);
                let _ = knead_log::read_blocks(&path, |_| {});
                let _ = knead_log::recover(&path, &scratch.join("recovered.mcap"));
            }
        }
    }));
    r.map_err(|e| {
        e.downcast_ref::<String>()
            .cloned()
            .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "panic".into())
    })
}

pub fn run(seconds: f64, only: Option<&str>) -> Result<Value, String> {
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    let crashes_dir = root().join("target/fuzz-crashes");
    let r = root();
    let mut seeds: Vec<(&str, Vec<Vec<u8>>)> = vec![
        (
            "scene",
            [
                files(&r.join("shared/scenes"), "toml"),
                files(&r.join("tests/data/bad"), "toml"),
            ]
            .concat(),
        ),
        ("launch", files(&r.join("shared/launch"), "toml")),
        (
            "lcs",
            [
                files(&r.join("shared/c3/problems"), "json"),
                files(&r.join("tests/data/bad"), "json"),
            ]
            .concat(),
        ),
        ("dat", files(&r.join("tests/data/siconos"), "dat")),
        ("mcap", vec![mcap_seed(dir.path())?]),
    ];
    if let Some(t) = only {
        if !TARGETS.contains(&t) {
            return Err(format!("--target: expected one of {TARGETS:?}, got `{t}`"));
        }
        seeds.retain(|(name, _)| *name == t);
    }
    // Quiet panics while fuzzing: they are counted, not printed.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let per = Duration::from_secs_f64(seconds / seeds.len() as f64);
    let mut report = serde_json::Map::new();
    let mut rng = Rng(0x2545_F491_4F6C_DD1D);
    for (target, corpus) in &seeds {
        if corpus.is_empty() {
            report.insert(
                target.to_string(),
                json!({ "executions": 0, "note": "no seed files found" }),
            );
            continue;
        }
        let start = Instant::now();
        let mut executions = 0u64;
        let mut crashes: Vec<(String, Vec<u8>)> = Vec::new();
        while start.elapsed() < per {
            let seed = &corpus[rng.below(corpus.len())];
            let input = mutate(seed, &mut rng);
            executions += 1;
            if let Err(msg) = exercise(target, &input, dir.path())
                && !crashes.iter().any(|(m, _)| m == &msg)
            {
                crashes.push((msg, input));
            }
        }
        let mut saved = Vec::new();
        for (i, (msg, input)) in crashes.iter().enumerate() {
            let _ = std::fs::create_dir_all(&crashes_dir);
            let p = crashes_dir.join(format!("{target}-{i}.bin"));
            let _ = std::fs::write(&p, input);
            saved.push(json!({ "message": msg, "input": p.display().to_string() }));
        }
        report.insert(
            target.to_string(),
            json!({
                "executions": executions,
                "executions_per_s": executions as f64 / start.elapsed().as_secs_f64(),
                "crashes": crashes.len(),
                "crash_inputs": saved,
            }),
        );
    }
    std::panic::set_hook(hook);
    Ok(json!({ "seconds": seconds, "targets": report }))
}

/// A table for people.
pub fn print(r: &Value) {
    println!(
        "{:<8} {:>11} {:>10} {:>8}",
        "target", "executions", "per s", "crashes"
    );
    if let Some(t) = r["targets"].as_object() {
        for (name, v) in t {
            println!(
                "{:<8} {:>11} {:>10.0} {:>8}",
                name,
                v["executions"],
                v["executions_per_s"].as_f64().unwrap_or(0.0),
                v["crashes"]
            );
            if let Some(inputs) = v["crash_inputs"].as_array() {
                for c in inputs {
                    println!(
                        "    {} → {}",
                        c["message"].as_str().unwrap_or(""),
                        c["input"].as_str().unwrap_or("")
                    );
                }
            }
        }
    }
}
