//! The receiving side of `knead bench bus`, run as a separate process
//! (`knead bench bus-peer --role event|poll|bare|uds`): prints `ready`, receives until its
//! stdin closes (or, for `uds`, until the socket closes), then prints one JSON line of
//! latency per block kind.

use std::io::{BufRead, Write};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use iceoryx2::prelude::*;
use knead_blocks::BlockKind;
use knead_bus::{BusNode, Flow, WaitLoop, Wake, bus_config_with_prefix};
use serde_json::{Map, Value};

use super::latency::Latency;
use super::ports::{KindReceiver, attach_all, bare_receivers, uds_receive, wrapped_receivers};

fn stop_on_stdin_close() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    std::thread::spawn(move || {
        let mut line = String::new();
        let stdin = std::io::stdin();
        while stdin
            .lock()
            .read_line(&mut line)
            .map(|n| n > 0)
            .unwrap_or(false)
        {
            line.clear();
        }
        flag.store(true, Ordering::Release);
    });
    stop
}

fn ready() {
    println!("ready");
    let _ = std::io::stdout().flush();
}

fn spin(
    receivers: &[Box<dyn KindReceiver>],
    lat: &mut [Latency],
    stop: &AtomicBool,
) -> Result<(), String> {
    let mut idle = 0u32;
    loop {
        let mut got = 0;
        for (i, r) in receivers.iter().enumerate() {
            got += r.drain(&mut lat[i])?;
        }
        if got == 0 {
            idle = idle.wrapping_add(1);
            if idle.is_multiple_of(4096) && stop.load(Ordering::Acquire) {
                // One last sweep so nothing sent before the stop is left out.
                for (i, r) in receivers.iter().enumerate() {
                    r.drain(&mut lat[i])?;
                }
                return Ok(());
            }
            core::hint::spin_loop();
        }
    }
}

/// Runs one receiving role; prints the result line.
pub fn run(role: &str, prefix: &str, uds: Option<&Path>) -> Result<(), String> {
    let mut lat: Vec<Latency> = BlockKind::ALL.iter().map(|_| Latency::default()).collect();
    match role {
        "event" | "poll" => {
            let node = BusNode::create_on("knead-bench-peer", prefix).map_err(|e| e.to_string())?;
            let receivers = wrapped_receivers(&node)?;
            let stop = stop_on_stdin_close();
            ready();
            if role == "poll" {
                spin(&receivers, &mut lat, &stop)?;
            } else {
                let mut wait = WaitLoop::new().interval(Duration::from_millis(50));
                attach_all(&mut wait, &receivers);
                let mut error = None;
                wait.run(|wake| {
                    if let Wake::Data(i) = wake
                        && let Err(e) = receivers[i].drain(&mut lat[i])
                    {
                        error = Some(e);
                        return Flow::Stop;
                    }
                    if stop.load(Ordering::Acquire) {
                        Flow::Stop
                    } else {
                        Flow::Continue
                    }
                })
                .map_err(|e| e.to_string())?;
                if let Some(e) = error {
                    return Err(e);
                }
                for (i, r) in receivers.iter().enumerate() {
                    r.drain(&mut lat[i])?;
                }
            }
        }
        "bare" => {
            let config = bus_config_with_prefix(prefix);
            let node = NodeBuilder::new()
                .config(&config)
                .create::<ipc::Service>()
                .map_err(|e| format!("{e:?}"))?;
            let receivers = bare_receivers(&node)?;
            let stop = stop_on_stdin_close();
            ready();
            spin(&receivers, &mut lat, &stop)?;
        }
        "uds" => {
            let path = uds.ok_or("--uds PATH is required for role uds")?;
            let stream =
                UnixStream::connect(path).map_err(|e| format!("{}: {e}", path.display()))?;
            ready();
            uds_receive(stream, &mut lat)?;
        }
        other => return Err(format!("unknown role `{other}` (event, poll, bare, uds)")),
    }
    let mut out = Map::new();
    for kind in BlockKind::ALL {
        out.insert(kind.info().name.to_string(), lat[kind as usize].to_json());
    }
    println!("{}", Value::Object(out));
    Ok(())
}
