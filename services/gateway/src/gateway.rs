//! The gateway process: one zenoh session to the peer host; local services out, the peer's
//! services in, and clock probes beside them.
//!
//! - **Out:** one thread per exported service, each waiting on its own subscriber (every sample
//!   the QoS buffers), so a point cloud's fragments never hold up the robot's state; each
//!   sample goes out as one zenoh `put` at its service's priority ([`priority`]) with
//!   congestion control *drop*, so a dead link holds a thread no longer than zenoh's drop
//!   deadline (5 ms here; 50 ms for a fragmented point cloud): what is dropped shows at the
//!   peer as a sequence gap.
//! - **In:** zenoh's callback only queues the sample (a full queue is counted); a thread of its
//!   own checks size and layout hash, books the sequence number, takes the stamps onto this
//!   host's clock and publishes the block on the local bus with the peer's sequence number.
//! - **Clock:** every `clock_probe_period` a query to the peer's clock key; the offset filter of
//!   [`crate::clock`]; no reply for `link_timeout` after the link was up reports it lost, the
//!   next reply reports it back.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU64, Ordering};
use std::thread;
use std::time::{Duration, Instant};

use crossbeam_channel::{RecvTimeoutError, bounded};
use knead_blocks::{BlockKind, Header};
use knead_bus::clock::monotonic_ns;
use knead_bus::{BusNode, Flow, NodeError, OpenError, WaitLoop, Wake};
use serde_json::Value;
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority};

use crate::clock::{OffsetEstimator, Probe};
use crate::config::GatewayConfig;
use crate::forward::{inbound, outbound};
use crate::stats::{ClockStats, ExportStats, ImportStats, LinkLoss, SeqStep, to_json};
use crate::wire;

/// Samples queued between zenoh's callback and the publishing thread.
const INBOUND_QUEUE: usize = 512;

/// Probes the offset filter keeps.
const OFFSET_WINDOW: usize = 32;

/// "No estimate yet" in the shared offset.
const NO_OFFSET: i64 = i64::MIN;

/// Why the gateway could not run.
#[derive(Debug, thiserror::Error)]
pub enum GatewayError {
    /// zenoh refused the configuration or could not open the session.
    #[error("zenoh session: {0}")]
    Session(String),
    /// zenoh could not declare a publisher, subscriber or queryable.
    #[error("zenoh: cannot declare the {what} on `{key}`: {detail}")]
    Declare {
        /// Publisher, subscriber or queryable.
        what: &'static str,
        /// Its key expression.
        key: String,
        /// zenoh's message.
        detail: String,
    },
    /// The local bus node could not be created.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// A local service could not be opened (e.g. another layout hash on this host).
    #[error(transparent)]
    Open(#[from] OpenError),
    /// The stats file could not be written.
    #[error("{path}: {source}")]
    Stats {
        /// The file.
        path: std::path::PathBuf,
        /// OS error.
        source: std::io::Error,
    },
}

fn declare<'k>(what: &'static str, key: &'k str) -> impl FnOnce(zenoh::Error) -> GatewayError + 'k {
    move |e| GatewayError::Declare {
        what,
        key: key.to_string(),
        detail: e.to_string(),
    }
}

/// The zenoh configuration: a peer with the file's endpoints and no scouting (the peer is
/// named, never discovered).
fn zenoh_config(config: &GatewayConfig) -> Result<zenoh::Config, GatewayError> {
    let json = serde_json::json!({
        "mode": "peer",
        "listen": { "endpoints": config.listen },
        "connect": {
            "endpoints": config.connect,
            "retry": { "period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2 },
        },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "transport": { "link": {
            // An express sample takes a batch of its own: 16 of them (zenoh's maximum) ride
            // out a few ms of a starved transmit task at 1 kHz; a point cloud is 13 batches
            // of 64 kB, room for one whole at its priority. Each export has a thread of its
            // own, so waiting 5 ms for a batch before dropping holds up no other service.
            "tx": { "queue": {
                "size": {
                    "control": 2, "real_time": 2, "interactive_high": 16, "interactive_low": 2,
                    "data_high": 8, "data": 4, "data_low": 16, "background": 2,
                },
                "congestion_control": { "drop": { "wait_before_drop": 5000 } },
            } },
            // No message larger than the largest block (zenoh's default is 1 GiB): a peer
            // cannot make this gateway buffer more than the inbound queue of blocks.
            "rx": { "max_message_size": max_block_size() + 4096 },
        } },
    });
    zenoh::Config::from_json5(&json.to_string()).map_err(|e| GatewayError::Session(e.to_string()))
}

/// Sets the stop flag when dropped: the threads of a `run` that returns early end too.
struct StopOnDrop(Arc<AtomicBool>);

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

/// The largest block's size in bytes.
fn max_block_size() -> usize {
    BlockKind::ALL.iter().map(|k| k.size()).max().unwrap_or(0)
}

/// What the publishing thread hands back.
struct Inbound {
    stats: Vec<(BlockKind, ImportStats)>,
}

/// Runs until SIGINT/SIGTERM; returns the stats (also written to `stats_json`).
pub fn run(config: &GatewayConfig, stats_json: Option<&Path>) -> Result<Value, GatewayError> {
    let started = Instant::now();
    let session = zenoh::open(zenoh_config(config)?)
        .wait()
        .map_err(|e| GatewayError::Session(e.to_string()))?;
    let stop = Arc::new(AtomicBool::new(false));
    let offset = Arc::new(AtomicI64::new(NO_OFFSET));

    // The clock: answer the peer's probes, probe the peer.
    let clock_key = wire::clock_key(&config.host);
    let _queryable = session
        .declare_queryable(&clock_key)
        .callback(|query| {
            let received = monotonic_ns();
            let reply = wire::clock_reply(received, monotonic_ns());
            let _ = query.reply(query.key_expr().clone(), reply.to_vec()).wait();
        })
        .wait()
        .map_err(declare("queryable", &clock_key))?;
    let clock = {
        let session = session.clone();
        let (stop, offset) = (stop.clone(), offset.clone());
        let config = config.clone();
        thread::Builder::new()
            .name("gateway-clock".into())
            .spawn(move || probe_clock(&session, &config, &stop, &offset, started))
            .expect("spawn the clock thread")
    };

    // Any early return below ends the threads already started.
    let _stop_on_return = StopOnDrop(stop.clone());

    // Out first: a thread per exported service. Its subscriber exists before the inbound
    // services do, which is what a launcher waits for (`ready_services`): no sample a local
    // producer publishes after that is missed.
    let node = BusNode::create("knead-gateway")?;
    node.cleanup_dead_nodes();
    let (opened_tx, opened_rx) = bounded::<Result<(), GatewayError>>(config.export.len());
    let exports: Vec<_> = config
        .export
        .iter()
        .map(|&kind| {
            let (session, stop, host) = (session.clone(), stop.clone(), config.host.clone());
            let opened = opened_tx.clone();
            thread::Builder::new()
                .name(format!("gateway-out-{}", kind.service()))
                .spawn(move || export(&session, &host, kind, &stop, opened))
                .expect("spawn an export thread")
        })
        .collect();
    drop(opened_tx);
    for _ in 0..exports.len() {
        match opened_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(e),
            Err(_) => panic!("an export thread died before it opened its ports"),
        }
    }

    // In: zenoh's callback checks the size and queues; a thread publishes.
    let early_refusals: Arc<Vec<(AtomicU64, AtomicU64)>> = Arc::new(
        config
            .import
            .iter()
            .map(|_| (AtomicU64::new(0), AtomicU64::new(0)))
            .collect(),
    );
    let (tx, rx) = bounded::<zenoh::sample::Sample>(INBOUND_QUEUE);
    let (ready_tx, ready_rx) = bounded::<Result<(), GatewayError>>(1);
    let inbound_thread = {
        let (stop, offset) = (stop.clone(), offset.clone());
        let config = config.clone();
        thread::Builder::new()
            .name("gateway-in".into())
            .spawn(move || publish_inbound(&config, rx, &stop, &offset, ready_tx))
            .expect("spawn the inbound thread")
    };
    match ready_rx.recv() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => return Err(e),
        Err(_) => panic!("the inbound thread died before it opened its ports"),
    }
    let peer_keys = wire::host_blocks(&config.peer);
    let subscriber = {
        let imports = config.import.clone();
        let peer = config.peer.clone();
        let early = early_refusals.clone();
        session
            .declare_subscriber(&peer_keys)
            .callback(move |sample| {
                let Some((i, kind)) = wire::kind_of_key(&peer, sample.key_expr().as_str())
                    .and_then(|k| imports.iter().position(|&x| x == k).map(|i| (i, k)))
                else {
                    return;
                };
                // Only whole blocks are queued: a peer cannot fill the queue with other sizes.
                let len = sample.payload().len();
                if len != kind.size() {
                    if early[i].0.fetch_add(1, Ordering::Relaxed) == 0 {
                        eprintln!(
                            "knead-gateway: {} from {peer}: refused: {len} bytes for a {}-byte {}",
                            kind.service(),
                            kind.size(),
                            kind.info().name
                        );
                    }
                } else if tx.try_send(sample).is_err() {
                    early[i].1.fetch_add(1, Ordering::Relaxed);
                }
            })
            .wait()
            .map_err(declare("subscriber", &peer_keys))?
    };
    eprintln!(
        "knead-gateway: {} ↔ {}: listening on {:?}, connecting to {:?}; out {:?}, in {:?}",
        config.host,
        config.peer,
        config.listen,
        config.connect,
        config
            .export
            .iter()
            .map(|k| k.service())
            .collect::<Vec<_>>(),
        config
            .import
            .iter()
            .map(|k| k.service())
            .collect::<Vec<_>>(),
    );

    // This thread waits for the end.
    while node.sleep(Duration::from_millis(100)) && !exports.iter().any(|t| t.is_finished()) {}
    stop.store(true, Ordering::Relaxed);
    let exported: Vec<ExportStats> = exports
        .into_iter()
        .map(|t| t.join().expect("an export thread panicked"))
        .collect();
    drop(subscriber);
    let mut inbound = inbound_thread.join().expect("the inbound thread panicked");
    for (i, (_, s)) in inbound.stats.iter_mut().enumerate() {
        s.refused_size += early_refusals[i].0.load(Ordering::Relaxed);
        s.queue_full = early_refusals[i].1.load(Ordering::Relaxed);
    }
    let (clock_stats, losses) = clock.join().expect("the clock thread panicked");
    let _ = session.close().wait();

    let exports: Vec<(BlockKind, ExportStats)> =
        config.export.iter().copied().zip(exported).collect();
    let json = to_json(
        &config.host,
        &config.peer,
        &exports,
        &inbound.stats,
        &clock_stats,
        &losses,
    );
    for (kind, s) in &exports {
        eprintln!(
            "knead-gateway: out {}: {} sent, {} refused by zenoh",
            kind.service(),
            s.sent,
            s.send_errors
        );
    }
    for (kind, s) in &inbound.stats {
        eprintln!(
            "knead-gateway: in {}: {} published, {} missing in {} gaps, {} refused (layout), {} refused (size), {} queue full",
            kind.service(),
            s.published,
            s.missing,
            s.gaps,
            s.refused_layout,
            s.refused_size,
            s.queue_full
        );
    }
    if let Some(path) = stats_json {
        let text = serde_json::to_string_pretty(&json).expect("stats serialise");
        std::fs::write(path, text + "\n").map_err(|source| GatewayError::Stats {
            path: path.to_path_buf(),
            source,
        })?;
    }
    Ok(json)
}

/// The zenoh priority of a service: the 1 kHz loop's inputs and the plans first, the bulk
/// point clouds last (each priority has its own queue on the link).
pub fn priority(kind: BlockKind) -> Priority {
    match kind {
        BlockKind::RobotState
        | BlockKind::RobotCommand
        | BlockKind::BridgeStatus
        | BlockKind::Plan => Priority::InteractiveHigh,
        BlockKind::DeformableState => Priority::DataHigh,
        BlockKind::SimTruth => Priority::Data,
        BlockKind::PointCloud | BlockKind::SimParticles => Priority::DataLow,
    }
}

/// An export thread: every sample of `kind`'s local service to the peer, until termination
/// or `stop`.
fn export(
    session: &zenoh::Session,
    host: &str,
    kind: BlockKind,
    stop: &AtomicBool,
    opened: crossbeam_channel::Sender<Result<(), GatewayError>>,
) -> ExportStats {
    let mut stats = ExportStats::default();
    let key = wire::block_key(host, kind);
    let ports = BusNode::create("knead-gateway-out")
        .map_err(GatewayError::from)
        .and_then(|node| {
            let out = outbound(&node, kind)?;
            let publisher = session
                .declare_publisher(key.clone())
                .congestion_control(CongestionControl::Drop)
                .priority(priority(kind))
                .express(true)
                .wait()
                .map_err(declare("publisher", &key))?;
            Ok((node, out, publisher))
        });
    let (_node, out, publisher) = match ports {
        Ok(p) => {
            let _ = opened.send(Ok(()));
            p
        }
        Err(e) => {
            let _ = opened.send(Err(e));
            return stats;
        }
    };
    let hash = kind.info().layout_hash();
    let mut wait = WaitLoop::new().interval(Duration::from_millis(100));
    wait.attach(out.wakeable());
    let mut last_seq = 0u64;
    let mut send = |bytes: &[u8], seq: u64| {
        if last_seq != 0 && seq > last_seq.saturating_add(1) {
            stats.local_missing = stats.local_missing.saturating_add(seq - last_seq - 1);
        }
        last_seq = seq;
        let sent = publisher
            .put(bytes.to_vec())
            .attachment(wire::attachment(hash, seq).to_vec())
            .wait();
        match sent {
            Ok(()) => {
                stats.sent += 1;
                stats.bytes += bytes.len() as u64;
            }
            Err(_) => stats.send_errors += 1,
        }
    };
    let exit = wait.run(|wake| {
        if wake == Wake::Tick && stop.load(Ordering::Relaxed) {
            return Flow::Stop;
        }
        out.drain(&mut send);
        Flow::Continue
    });
    // What arrived between the last wake-up and the end still goes out.
    out.drain(&mut send);
    if let Err(e) = exit {
        eprintln!("knead-gateway: out {}: wait loop: {e}", kind.service());
    }
    stats
}

/// The publishing thread: every queued peer sample checked, booked and published here.
fn publish_inbound(
    config: &GatewayConfig,
    rx: crossbeam_channel::Receiver<zenoh::sample::Sample>,
    stop: &AtomicBool,
    offset: &AtomicI64,
    ready: crossbeam_channel::Sender<Result<(), GatewayError>>,
) -> Inbound {
    let mut stats: Vec<(BlockKind, ImportStats)> = config
        .import
        .iter()
        .map(|&k| (k, ImportStats::default()))
        .collect();
    let opened = BusNode::create("knead-gateway-in")
        .map_err(GatewayError::from)
        .and_then(|node| {
            let ends = config
                .import
                .iter()
                .map(|&k| inbound(&node, k))
                .collect::<Result<Vec<_>, _>>()?;
            Ok((node, ends))
        });
    let (_node, mut ends) = match opened {
        Ok(v) => {
            let _ = ready.send(Ok(()));
            v
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return Inbound { stats };
        }
    };
    let hashes: Vec<u64> = config
        .import
        .iter()
        .map(|k| k.info().layout_hash())
        .collect();
    let mut last_gap_line = vec![None::<Instant>; ends.len()];
    loop {
        let sample = match rx.recv_timeout(Duration::from_millis(50)) {
            Ok(s) => s,
            Err(RecvTimeoutError::Timeout) if !stop.load(Ordering::Relaxed) => continue,
            Err(_) => break,
        };
        let Some(i) = wire::kind_of_key(&config.peer, sample.key_expr().as_str())
            .and_then(|k| config.import.iter().position(|&x| x == k))
        else {
            continue;
        };
        let (kind, s) = &mut stats[i];
        let Some((hash, seq)) = sample
            .attachment()
            .and_then(|a| wire::read_attachment(&a.to_bytes()))
        else {
            count(&mut s.refused_size, *kind, &config.peer, || {
                "refused: no 16-byte layout-hash and sequence attachment".into()
            });
            continue;
        };
        if hash != hashes[i] {
            count(&mut s.refused_layout, *kind, &config.peer, || {
                OpenError::LayoutMismatch {
                    service: knead_bus::service_name(kind.service()),
                    block: kind.info().name,
                    ours: format!("{:016x}", hashes[i]),
                    theirs: format!("{hash:016x}"),
                }
                .to_string()
            });
            continue;
        }
        let body = sample.payload().to_bytes();
        if body.len() != kind.size() {
            count(&mut s.refused_size, *kind, &config.peer, || {
                format!(
                    "refused: {} bytes for a {}-byte {}",
                    body.len(),
                    kind.size(),
                    kind.info().name
                )
            });
            continue;
        }
        let header_seq = Header::read_from(&body).map(|h| h.seq);
        if seq == 0 || header_seq != Some(seq) {
            count(&mut s.refused_header, *kind, &config.peer, || {
                format!(
                    "refused: attachment seq {seq}, header seq {header_seq:?} (expected equal and ≥ 1)"
                )
            });
            continue;
        }
        // Until the first clock estimate the peer's stamps cannot be put on this clock (two
        // hosts' CLOCK_MONOTONIC differ by their uptimes): count, do not publish.
        let offset_ns = offset.load(Ordering::Relaxed);
        if offset_ns == NO_OFFSET {
            count(&mut s.unsynced, *kind, &config.peer, || {
                "waiting for the first clock estimate; samples before it are counted as unsynced, not published".into()
            });
            continue;
        }
        let step = s.step(seq);
        let line = match step {
            SeqStep::Gap { missing } => Some(format!(
                "sequence gap before seq {seq}: {missing} samples missing ({} in {} gaps so far)",
                s.missing, s.gaps
            )),
            SeqStep::Restart => Some(format!(
                "sequence restarted at {seq} ({} restarts so far)",
                s.restarts
            )),
            SeqStep::Next => None,
        };
        // At most one line a second per service: a peer cannot flood the log.
        let now = Instant::now();
        if let Some(line) = line
            && last_gap_line[i].is_none_or(|t| now - t > Duration::from_secs(1))
        {
            last_gap_line[i] = Some(now);
            eprintln!(
                "knead-gateway: {} from {}: {line}",
                kind.service(),
                config.peer
            );
        }
        match ends[i].publish(&body, offset_ns) {
            Ok(h) => {
                s.published += 1;
                let hop_ns = h.stamp_ns.saturating_sub(h.original_stamp_ns);
                let _ = s.hop_us.record((hop_ns / 1000).max(1));
            }
            Err(e) => count(&mut s.publish_errors, *kind, &config.peer, || {
                format!("not published: {e}")
            }),
        }
    }
    Inbound { stats }
}

/// Counts one sample in `counter`; the first one's reason goes to stderr (a peer that sends
/// nothing but bad samples writes one line, not one a sample).
fn count(counter: &mut u64, kind: BlockKind, peer: &str, why: impl FnOnce() -> String) {
    if *counter == 0 {
        eprintln!("knead-gateway: {} from {peer}: {}", kind.service(), why());
    }
    *counter = counter.saturating_add(1);
}

/// The clock thread: probes the peer, keeps the offset estimate, reports link losses.
fn probe_clock(
    session: &zenoh::Session,
    config: &GatewayConfig,
    stop: &AtomicBool,
    offset: &AtomicI64,
    started: Instant,
) -> (ClockStats, Vec<LinkLoss>) {
    let key = wire::clock_key(&config.peer);
    let period = Duration::from_secs_f64(config.clock_probe_period);
    let timeout = Duration::from_secs_f64(config.link_timeout);
    let mut filter = OffsetEstimator::new(OFFSET_WINDOW);
    let mut stats = ClockStats::default();
    let mut losses: Vec<LinkLoss> = Vec::new();
    let mut last_reply: Option<Instant> = None;
    let mut down = false;
    while !stop.load(Ordering::Relaxed) {
        let next = Instant::now() + period;
        let t1 = monotonic_ns();
        let answer = session
            .get(&key)
            .timeout(timeout)
            .wait()
            .ok()
            .and_then(|replies| replies.recv().ok())
            .and_then(|reply| {
                reply
                    .result()
                    .ok()
                    .map(|s| s.payload().to_bytes().into_owned())
            })
            .and_then(|bytes| wire::read_clock_reply(&bytes));
        let t4 = monotonic_ns();
        let now = Instant::now();
        match answer {
            Some((t2, t3)) => {
                filter.add(Probe { t1, t2, t3, t4 });
                if let Some(est) = filter.estimate() {
                    offset.store(est.offset_ns, Ordering::Relaxed);
                }
                if down {
                    down = false;
                    let silent = last_reply.map_or(0.0, |t| (now - t).as_secs_f64() * 1e3);
                    if let Some(l) = losses.last_mut() {
                        l.silent_ms = silent;
                    }
                    eprintln!(
                        "knead-gateway: link to {} back after {silent:.0} ms without a clock reply",
                        config.peer
                    );
                } else if last_reply.is_none() {
                    eprintln!(
                        "knead-gateway: link to {} up; clock offset {} ns (round trip {} ns)",
                        config.peer,
                        filter.estimate().map_or(0, |e| e.offset_ns),
                        filter.estimate().map_or(0, |e| e.round_trip_ns),
                    );
                }
                last_reply = Some(now);
            }
            None => {
                stats.unanswered += 1;
                if let Some(t) = last_reply
                    && !down
                    && now - t >= timeout
                {
                    down = true;
                    // A peer that ended closes its zenoh session, which ends ours to it at
                    // once; a cut link leaves the session up until its lease runs out.
                    let peer_closed = session.info().peers_zid().wait().next().is_none();
                    losses.push(LinkLoss {
                        at_s: (now - started).as_secs_f64(),
                        silent_ms: 0.0,
                        peer_closed,
                    });
                    eprintln!(
                        "knead-gateway: link to {} {}: no clock reply for {:.0} ms",
                        config.peer,
                        if peer_closed {
                            "closed by the peer"
                        } else {
                            "lost"
                        },
                        (now - t).as_secs_f64() * 1e3
                    );
                }
            }
        }
        let wait = next.saturating_duration_since(Instant::now());
        thread::sleep(wait.min(period));
    }
    let est = filter.estimate();
    let (accepted, rejected) = filter.counts();
    stats.offset_ns = est.map(|e| e.offset_ns);
    stats.round_trip_ns = est.map(|e| e.round_trip_ns);
    stats.probes = accepted;
    stats.rejected = rejected;
    (stats, losses)
}
