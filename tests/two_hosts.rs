//! The set split across two hosts over zenoh (knead-gateway), with real network separation:
//! two network namespaces joined by a veth pair, each with its own iceoryx2 bus (prefix) and
//! its own gateway, running the shipped two-host launch files. The closed loop runs across
//! the link; the link is cut for 500 ms and restored. Also: a peer with another layout hash is
//! refused (an independent zenoh peer, the Python binding), and bad configurations name the
//! file and field.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use knead_blocks::{
    BlockKind, BridgeStatus, HEADER_FLAG_FORWARDED, Header, Message, Plan, bridge_mode, from_bytes,
    hold_reason,
};
use knead_bus::PREFIX_ENV;
use knead_bus::clock::monotonic_ns;
use knead_tests::{
    Guarded, TestBus, knead_ok, shipped_launch, venv_python, workspace_bin, workspace_root,
};

fn ip(args: &[&str]) {
    let out = Command::new("ip")
        .args(args)
        .output()
        .expect("run ip (iproute2)");
    assert!(
        out.status.success(),
        "ip {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Two network namespaces, `rt` (10.77.0.1) and `ws` (10.77.0.2), joined by a veth pair;
/// removed (with the pair) on drop.
struct TwoHosts {
    rt: String,
    ws: String,
    rt_link: String,
}

impl TwoHosts {
    fn create() -> TwoHosts {
        let id = std::process::id() % 100_000;
        let (rt, ws) = (format!("knrt{id}"), format!("knws{id}"));
        let (rt_link, ws_link) = (format!("kr{id}"), format!("kw{id}"));
        let hosts = TwoHosts {
            rt: rt.clone(),
            ws: ws.clone(),
            rt_link: rt_link.clone(),
        };
        ip(&["netns", "add", &rt]);
        ip(&["netns", "add", &ws]);
        ip(&[
            "link", "add", &rt_link, "type", "veth", "peer", "name", &ws_link,
        ]);
        ip(&["link", "set", &rt_link, "netns", &rt]);
        ip(&["link", "set", &ws_link, "netns", &ws]);
        for (ns, link, addr) in [
            (&rt, &rt_link, "10.77.0.1/24"),
            (&ws, &ws_link, "10.77.0.2/24"),
        ] {
            ip(&["-n", ns, "addr", "add", addr, "dev", link]);
            ip(&["-n", ns, "link", "set", link, "up"]);
            ip(&["-n", ns, "link", "set", "lo", "up"]);
        }
        hosts
    }

    fn set_link(&self, up: bool) {
        ip(&[
            "-n",
            &self.rt,
            "link",
            "set",
            &self.rt_link,
            if up { "up" } else { "down" },
        ]);
    }
}

impl Drop for TwoHosts {
    fn drop(&mut self) {
        for ns in [&self.rt, &self.ws] {
            let _ = Command::new("ip").args(["netns", "del", ns]).status();
        }
    }
}

/// `knead launch FILE` inside namespace `ns`, on `bus`, its stderr to `log`.
fn launch_in(ns: &str, file: &Path, duration: &str, bus: &TestBus, log: &Path) -> Guarded {
    Guarded::spawn(
        Command::new("ip")
            .args(["netns", "exec", ns])
            .arg(workspace_bin("knead"))
            .arg("launch")
            .arg(file)
            .args(["--duration", duration, "--json"])
            .env(PREFIX_ENV, &bus.prefix)
            .current_dir(workspace_root())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(log).unwrap()),
    )
}

fn json_file(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

fn import<'a>(gateway: &'a serde_json::Value, service: &str) -> &'a serde_json::Value {
    gateway["import"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["service"] == service)
        .unwrap_or_else(|| panic!("no import of {service}: {gateway}"))
}

#[test]
fn the_closed_loop_runs_across_two_hosts_and_holds_through_a_500_ms_link_cut() {
    let hosts = TwoHosts::create();
    let dir = tempfile::tempdir().unwrap();
    let (rt_dir, ws_dir) = (dir.path().join("rt"), dir.path().join("ws"));
    // Both hosts share this machine's two cores: the sim runs at half the wall clock.
    let rt_text = shipped_launch("two-host-rt.toml", &rt_dir);
    assert!(rt_text.contains("\"--realtime\","));
    let rt_file = dir.path().join("rt.toml");
    std::fs::write(
        &rt_file,
        rt_text.replace("\"--realtime\",", "\"--realtime\", \"--pace\", \"0.5\","),
    )
    .unwrap();
    let ws_file = dir.path().join("ws.toml");
    std::fs::write(
        &ws_file,
        shipped_launch("two-host-workstation.toml", &ws_dir),
    )
    .unwrap();
    let (rt_bus, ws_bus) = (TestBus::new("twort"), TestBus::new("twows"));

    let ws = launch_in(
        &hosts.ws,
        &ws_file,
        "wall:120s",
        &ws_bus,
        &dir.path().join("ws.log"),
    );
    let mut rt = launch_in(
        &hosts.rt,
        &rt_file,
        "8s",
        &rt_bus,
        &dir.path().join("rt.log"),
    );

    // Watch the RT box's bridge; once it has followed plans for a second, cut the link.
    let node = knead_bus::BusNode::create_on("two-host-test", &rt_bus.prefix).unwrap();
    let status = node.subscriber::<BridgeStatus>().create().unwrap();
    let start = Instant::now();
    // A second of ARMED in all (a late plan under load may make it hold for a moment),
    // and ARMED at the cut.
    let mut armed_polls = 0u32;
    let mut armed_now = false;
    let mut last_seq = 0;
    while armed_polls < 50 || !armed_now {
        assert!(
            start.elapsed() < Duration::from_secs(90),
            "the bridge never followed a plan across the link:\n{}",
            std::fs::read_to_string(dir.path().join("rt.log")).unwrap_or_default()
        );
        if let Ok(Some(s)) = status.latest()
            && s.header.seq != last_seq
        {
            last_seq = s.header.seq;
            armed_now = s.mode == bridge_mode::ARMED;
            armed_polls += u32::from(armed_now);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let cut_ns = monotonic_ns();
    hosts.set_link(false);
    std::thread::sleep(Duration::from_millis(500));
    hosts.set_link(true);
    let restored_ns = monotonic_ns();

    let rt_status = rt.0.wait().unwrap();
    // The RT half ended at its duration; end the workstation's too.
    unsafe { libc::kill(ws.0.id() as i32, libc::SIGINT) };
    let mut ws = ws;
    let ws_status = ws.0.wait().unwrap();
    let log = |name: &str| std::fs::read_to_string(dir.path().join(name)).unwrap_or_default();
    assert!(
        rt_status.success(),
        "RT half: {rt_status}\n{}",
        log("rt.log")
    );
    assert!(
        ws_status.success(),
        "workstation half: {ws_status}\n{}",
        log("ws.log")
    );
    eprintln!(
        "RT box:\n{}\nworkstation:\n{}",
        log("rt.log"),
        log("ws.log")
    );

    let summary = json_file(&rt_dir.join("summary.json"));
    let gw_rt = json_file(&rt_dir.join("gateway.json"));
    let gw_ws = json_file(&ws_dir.join("gateway.json"));
    for p in summary["launch"]["processes"].as_array().unwrap() {
        assert_eq!(p["exit"], "exit 0", "{p}");
    }

    // The recorder on the RT box logged the workstation's estimates and plans, forwarded.
    let mcap = rt_dir.join("run.mcap");
    let mut seqs: BTreeMap<BlockKind, Vec<u64>> = BTreeMap::new();
    let mut plans: BTreeMap<u64, Header> = BTreeMap::new();
    let mut statuses: Vec<Box<BridgeStatus>> = Vec::new();
    knead_log::read_blocks(&mcap, |m| {
        if let Some(h) = Header::read_from(m.body) {
            seqs.entry(m.kind).or_default().push(h.seq);
            if matches!(m.kind, BlockKind::Plan | BlockKind::DeformableState) {
                assert_eq!(
                    h.flags & HEADER_FLAG_FORWARDED,
                    HEADER_FLAG_FORWARDED,
                    "{:?}",
                    m.kind
                );
                assert!(h.original_stamp_ns > 0 && h.original_stamp_ns <= h.stamp_ns);
            } else {
                assert_eq!(h.flags & HEADER_FLAG_FORWARDED, 0, "{:?}", m.kind);
            }
            if m.kind == BlockKind::Plan {
                plans.insert(h.seq, h);
            }
        }
        if m.kind == BlockKind::BridgeStatus
            && let Some(s) = from_bytes::<BridgeStatus>(m.body)
        {
            statuses.push(s);
        }
    })
    .unwrap();
    assert!(plans.len() > 20, "{} plans crossed the link", plans.len());
    assert!(
        seqs.get(&BlockKind::DeformableState)
            .is_some_and(|v| v.len() > 20)
    );

    // Nothing lost silently: every sequence gap in the RT log's forwarded topics is a gap the
    // RT gateway counted, and the log's local topics have none.
    for (kind, service) in [
        (BlockKind::Plan, "plan"),
        (BlockKind::DeformableState, "estimate/deformable"),
    ] {
        let v = &seqs[&kind];
        let in_log = v
            .windows(2)
            .map(|w| w[1].saturating_sub(w[0] + 1))
            .sum::<u64>();
        let counted = import(&gw_rt, service)["missing"].as_u64().unwrap();
        assert_eq!(
            in_log, counted,
            "{service}: gaps in the log vs the gateway's count"
        );
        assert_eq!(
            import(&gw_rt, service)["published"].as_u64().unwrap(),
            v.len() as u64,
            "{service}"
        );
    }
    // Across the link, both ways: every sample the sending gateway put is published by the
    // receiving one or counted missing in a gap (the ones before the link first came up aside).
    // The tail bound: 0.2 s of each service's rate (1 kHz, 50 Hz, 20 Hz), plus 2.
    for (from, to, service, max_tail) in [
        (&gw_rt, &gw_ws, "robot/state", 202),
        (&gw_rt, &gw_ws, "camera/points", 12),
        (&gw_ws, &gw_rt, "estimate/deformable", 6),
        (&gw_ws, &gw_rt, "plan", 6),
    ] {
        let sent = from["export"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["service"] == service)
            .unwrap()["sent"]
            .as_u64()
            .unwrap();
        let got = import(to, service);
        let n = |k: &str| got[k].as_u64().unwrap();
        // Up to the last sample received, every one is published or counted missing.
        assert_eq!(
            n("first_seq") - 1 + n("published") + n("missing"),
            n("last_seq"),
            "{service}: {got}"
        );
        // After it, only the tail a closing session can drop uncounted (zenoh's drop
        // congestion tells no one; README, Known limits): the last samples put before the
        // sending half ended: at most 0.2 s of samples, a guard against a real loss.
        let tail = sent - n("last_seq").min(sent);
        assert!(
            n("last_seq") <= sent && tail <= max_tail,
            "{service}: {sent} sent, {got}"
        );
        if tail > 0 {
            eprintln!(
                "{service}: the last {tail} of {sent} put before the session closed were not received"
            );
        }
    }
    let forwarded_gaps: u64 = ["plan", "estimate/deformable"]
        .iter()
        .map(|s| import(&gw_rt, s)["missing"].as_u64().unwrap())
        .sum();
    assert_eq!(
        summary["log"]["lost_samples"].as_u64().unwrap(),
        forwarded_gaps,
        "{}",
        summary["log"]
    );
    for g in [&gw_rt, &gw_ws] {
        for s in g["import"].as_array().unwrap() {
            assert_eq!(s["refused_layout"], 0, "{s}");
            assert_eq!(s["refused_size"], 0, "{s}");
            assert_eq!(s["publish_errors"], 0, "{s}");
            assert_eq!(s["queue_full"], 0, "{s}");
        }
        // Both hosts run on one kernel: the true offset is 0, and the estimate is within half
        // the round trip of its probe.
        let (offset, rtt) = (
            g["clock"]["offset_ns"].as_i64().unwrap(),
            g["clock"]["round_trip_ns"].as_u64().unwrap(),
        );
        assert!(offset.unsigned_abs() <= rtt / 2 + 1, "{}", g["clock"]);
        // The cut was seen as a link loss, silent at least as long as the cut. (The
        // workstation also sees the RT half end, as a closed session, not a loss; a loaded
        // machine may add a short silence of its own.)
        let longest = g["link"]["events"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|e| e["kind"] == "lost")
            .map(|e| e["silent_ms"].as_f64().unwrap())
            .fold(0.0, f64::max);
        assert!(longest >= 500.0, "{}", g["link"]);
    }

    // The link cut: the bridge was following plans, held on a stale plan within its budget,
    // and re-armed on a fresh plan after the link returned.
    let scene =
        knead_model::load_scene(&workspace_root().join("shared/scenes/flatten.toml")).unwrap();
    let budget_ns = (scene.spec.bridge.stale_budget * 1e9) as i64;
    // The hold the cut caused is the one the bridge is in 400 ms into it: no plan can
    // reach it then. (At the cut's edges a plan in flight can still land, and under load
    // a late plan can make the bridge hold a moment before the cut, so the statuses just
    // around it are not the test.) That hold began on a stale plan, past its budget, and
    // ended only on a plan from after the link came back.
    let mid = statuses
        .iter()
        .position(|s| s.header.stamp_ns >= cut_ns + 400_000_000)
        .expect("statuses during the cut");
    assert_eq!(
        (statuses[mid].mode, statuses[mid].hold_reason),
        (bridge_mode::HOLD, hold_reason::STALE_PLAN),
        "400 ms into the cut"
    );
    let start = statuses[..mid]
        .iter()
        .rposition(|s| s.mode != bridge_mode::HOLD)
        .map_or(0, |i| i + 1);
    let hold = &statuses[start];
    assert_eq!(hold.hold_reason, hold_reason::STALE_PLAN);
    let before = statuses[..start]
        .iter()
        .rposition(|s| s.mode == bridge_mode::ARMED)
        .expect("the bridge was never ARMED before the cut");
    assert!(
        cut_ns.saturating_sub(statuses[before].header.stamp_ns) < 2_000_000_000,
        "the bridge last followed a plan {} ms before the cut",
        cut_ns.saturating_sub(statuses[before].header.stamp_ns) / 1_000_000
    );
    let held_plan = &plans[&hold.plan_seq];
    let age_ns = hold.header.scene_time_ns - held_plan.scene_time_ns;
    assert!(
        age_ns > budget_ns && age_ns <= budget_ns + 2_000_000,
        "held at plan age {age_ns} ns, budget {budget_ns} ns"
    );
    // Whenever the bridge followed a plan, that plan was within its budget (the bridge
    // publishes a status every tick: a re-arm on a stale plan, even for one tick, shows).
    for st in statuses.iter().filter(|s| s.mode == bridge_mode::ARMED) {
        if let Some(p) = plans.get(&st.plan_seq) {
            let age = st.header.scene_time_ns - p.scene_time_ns;
            assert!(
                age <= budget_ns + 1_000_000,
                "ARMED on plan {} at age {age} ns, budget {budget_ns} ns",
                st.plan_seq
            );
        }
    }
    let rearm = statuses[mid..]
        .iter()
        .find(|s| s.mode == bridge_mode::ARMED)
        .expect("no re-arm after the link returned");
    assert!(rearm.plan_seq > hold.plan_seq);
    assert!(
        rearm.header.stamp_ns > restored_ns,
        "re-armed before the link returned"
    );
    let task = &summary["task"];
    assert!(task["reached"].is_boolean(), "{task}");

    // The hop is a stage of its own in `knead latency`.
    let out = knead_ok(&["latency".as_ref(), mcap.as_os_str(), "--json".as_ref()]);
    let latency: serde_json::Value = serde_json::from_slice(&out).unwrap();
    for stage in ["hop planner", "hop estimator"] {
        assert!(
            latency["stages"][stage]["transport_us"]["count"]
                .as_u64()
                .unwrap_or(0)
                > 0,
            "{stage}: {}",
            latency["stages"]
        );
    }
    eprintln!(
        "two hosts: cut at {:.3} s for {:.0} ms; HOLD at scene {:.3} s (plan age {:.1} ms, budget {:.0} ms); re-armed at scene {:.3} s, {:.0} ms after the link returned",
        (cut_ns - statuses[0].header.stamp_ns) as f64 * 1e-9,
        (restored_ns - cut_ns) as f64 * 1e-6,
        hold.header.scene_time_ns as f64 * 1e-9,
        age_ns as f64 * 1e-6,
        budget_ns as f64 * 1e-6,
        rearm.header.scene_time_ns as f64 * 1e-9,
        (rearm.header.stamp_ns - restored_ns) as f64 * 1e-6,
    );
    for (host, g) in [("RT box", &gw_rt), ("workstation", &gw_ws)] {
        for s in g["import"].as_array().unwrap() {
            eprintln!(
                "hop → {host}: {:>20}: p50 {} µs, p99 {} µs, max {} µs, {} published, {} missing in {} gaps",
                s["service"].as_str().unwrap(),
                s["hop_us"]["p50"],
                s["hop_us"]["p99"],
                s["hop_us"]["max"],
                s["published"],
                s["missing"],
                s["gaps"]
            );
        }
        eprintln!("{host}: clock {} link {}", g["clock"], g["link"]);
    }
    eprintln!("task: {task}");
}

/// A gateway config on loopback: this host `rt`, the peer `workstation`, importing `plan`.
fn loopback_config(dir: &Path, port: u16) -> PathBuf {
    let path = dir.join("gw.toml");
    std::fs::write(
        &path,
        format!(
            "[gateway]\nhost = \"rt\"\npeer = \"workstation\"\nlisten = [\"tcp/127.0.0.1:{port}\"]\nimport = [\"plan\"]\n\
             # a loaded machine may answer a probe slowly: it still counts\nlink_timeout = 2.0\n"
        ),
    )
    .unwrap();
    path
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[test]
fn a_peer_on_another_clock_is_mapped_onto_ours_and_one_with_another_layout_hash_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let port = free_port();
    let config = loopback_config(dir.path(), port);
    let bus = TestBus::new("gwhash");
    let stats = dir.path().join("gateway.json");
    let mut gateway = Guarded::spawn(
        Command::new(workspace_bin("knead-gateway"))
            .arg("--config")
            .arg(&config)
            .arg("--stats-json")
            .arg(&stats)
            .env(PREFIX_ENV, &bus.prefix)
            .stderr(std::fs::File::create(dir.path().join("gw.log")).unwrap()),
    );
    let node = knead_bus::BusNode::create_on("hash-test", &bus.prefix).unwrap();
    let plans = node.subscriber::<Plan>().every_sample().create().unwrap();
    let ours = Plan::info().layout_hash();
    let theirs = ours ^ 0x5a5a_0000_0000_0001;
    let size = size_of::<Plan>();
    // Three samples from a build with another layout, one of the wrong size, then three good.
    let mut send: Vec<String> = (1..=3).map(|s| format!("{theirs:x}:{s}")).collect();
    send.push(format!("{ours:x}:4:{}", size - 8));
    send.extend((5..=7).map(|s| format!("{ours:x}:{s}")));
    // The peer's clock runs 5 s ahead of ours, as another host's would.
    let skew_ns: i64 = 5_000_000_000;
    let before_ns = monotonic_ns();
    let out = Command::new(venv_python())
        .arg(workspace_root().join("tests/python/zenoh_peer.py"))
        .args(["--connect", &format!("tcp/127.0.0.1:{port}")])
        .args([
            "--clock-key",
            "knead-clock/workstation",
            "--skew-ns",
            &skew_ns.to_string(),
        ])
        .args([
            "--key",
            "knead/workstation/plan",
            "--size",
            &size.to_string(),
        ])
        .args(send.iter().flat_map(|s| ["--send".to_string(), s.clone()]))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "zenoh peer: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut got = Vec::new();
    while got.len() < 3 && Instant::now() < deadline {
        while let Ok(Some(p)) = plans.receive() {
            got.push((p.header.seq, p.header.flags));
            // The peer's publish stamp, taken onto this host's clock: between the peer's start
            // and now here (a wrong offset or sign puts it 5 or 10 s off).
            let original = p.header.original_stamp_ns;
            // (1 s of slack for the estimate's error on a loaded machine: half a round trip.)
            assert!(
                original + 1_000_000_000 >= before_ns && original <= monotonic_ns() + 1_000_000_000,
                "peer stamp {original} not within 1 s of [{before_ns}, now]"
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    unsafe { libc::kill(gateway.0.id() as i32, libc::SIGTERM) };
    assert!(gateway.0.wait().unwrap().success());
    let log = std::fs::read_to_string(dir.path().join("gw.log")).unwrap();
    assert_eq!(
        got,
        (5..=7)
            .map(|s| (s, HEADER_FLAG_FORWARDED))
            .collect::<Vec<_>>(),
        "only the good samples are published, with their sequence numbers\n{log}"
    );
    let one_host = knead_bus::OpenError::LayoutMismatch {
        service: "knead/plan".into(),
        block: Plan::info().name,
        ours: format!("{ours:016x}"),
        theirs: format!("{theirs:016x}"),
    }
    .to_string();
    assert!(log.contains(&one_host), "expected `{one_host}` in\n{log}");
    assert!(
        log.contains(&format!("{} bytes for a {size}-byte", size - 8)),
        "{log}"
    );
    let s = json_file(&stats);
    let plan = import(&s, "plan");
    assert_eq!(plan["refused_layout"], 3, "{plan}");
    assert_eq!(plan["refused_size"], 1, "{plan}");
    assert_eq!(plan["published"], 3, "{plan}");
    // Seq 4 was refused, so 5 follows 3's absence: the refused ones were never booked.
    assert_eq!(plan["missing"], 0, "{plan}");
    // The clock estimate found the peer's skew, within half its probe's round trip.
    let (offset, rtt) = (
        s["clock"]["offset_ns"].as_i64().unwrap(),
        s["clock"]["round_trip_ns"].as_i64().unwrap(),
    );
    assert!((offset - skew_ns).abs() <= rtt / 2 + 1, "{}", s["clock"]);
}

#[test]
fn bad_gateway_configs_are_refused_naming_the_file_and_the_field() {
    let dir = tempfile::tempdir().unwrap();
    for (name, text, field, what) in [
        (
            "unknown-service.toml",
            "[gateway]\nhost = \"rt\"\npeer = \"ws\"\nlisten = [\"tcp/10.77.0.1:7447\"]\nimport = [\"plans\"]\n",
            "gateway.import[0]",
            "unknown service \"plans\"",
        ),
        (
            "bad-address.toml",
            "[gateway]\nhost = \"rt\"\npeer = \"ws\"\nconnect = [\"tcp/10.77.0.300:7447\"]\nimport = [\"plan\"]\n",
            "gateway.connect[0]",
            "expected a zenoh endpoint tcp/IP:PORT",
        ),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let out = Command::new(workspace_bin("knead-gateway"))
            .arg("--config")
            .arg(&path)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(
            err.contains(&path.display().to_string()) && err.contains(field) && err.contains(what),
            "{err}"
        );
        assert_eq!(err.lines().count(), 1, "{err}");
    }
    // `knead launch --check` asks the gateway: the shipped file passes, a bad one is named.
    let check = |launch: &Path| {
        let out = Command::new(workspace_bin("knead"))
            .args(["launch"])
            .arg(launch)
            .arg("--check")
            .current_dir(workspace_root())
            .output()
            .unwrap();
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stdout).to_string()
                + &String::from_utf8_lossy(&out.stderr),
        )
    };
    let shipped = workspace_root().join("shared/launch/two-host-workstation.toml");
    let (ok, text) = check(&shipped);
    assert!(
        ok && text.contains("gateway config shared/launch/gateway-workstation.toml is valid"),
        "{text}"
    );
    let bad = dir.path().join("bad-launch.toml");
    let launch = std::fs::read_to_string(&shipped).unwrap().replace(
        "shared/launch/gateway-workstation.toml",
        &dir.path()
            .join("unknown-service.toml")
            .display()
            .to_string(),
    );
    std::fs::write(&bad, launch).unwrap();
    let (ok, text) = check(&bad);
    assert!(
        !ok && text.contains("gateway.import[0]: unknown service \"plans\""),
        "{text}"
    );
}
