//! The recorder's core: subscribe to every block service with the deepest buffer its QoS
//! allows, copy each sample out of shared memory into a pooled buffer on the wake-up thread,
//! and hand it over a bounded queue to the writer thread, which alone does file I/O.
//!
//! Producers never wait for the recorder (iceoryx2's safe overflow). If the writer falls
//! behind, the queue fills, the wake-up thread waits on it, samples accumulate in the
//! subscriber buffers (2 s at 1 kHz), and only past that are they overwritten: every such
//! loss shows as a gap in the producer's sequence numbers, counted per topic in
//! [`RecorderStats`] and in the file's `knead.recorder` metadata record.
//!
//! Discovery: the recorder subscribes to every block service it knows (creating them, as it
//! starts first), and every few seconds lists the bus for `knead/` services it does not
//! know, naming each once on stderr, since it cannot decode them.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::thread;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender, bounded, unbounded};
use knead_blocks::{Block, BlockKind, as_bytes, with_block};
use knead_bus::{BusNode, Flow, OpenError, Subscriber, WaitLoop, Wake, Wakeable};
use knead_log::{LogWriter, LogWriterOptions, RunMetadata, ViewChannel, Views};

use crate::stats::RecorderStats;

/// How the recorder runs.
#[derive(Debug, Clone)]
pub struct RecorderConfig {
    /// Output file.
    pub out: PathBuf,
    /// Metadata written at the start of the file.
    pub metadata: RunMetadata,
    /// How often the open chunk is closed (bounds what a `kill -9` loses).
    pub flush_every: Duration,
    /// Samples queued between the wake-up thread and the writer thread.
    pub queue: usize,
    /// Stop after this long (None: until SIGINT/SIGTERM).
    pub duration: Option<Duration>,
    /// EE sphere radius drawn in `/scene` (m).
    pub ee_radius: f64,
    /// Network joints drawn in `/scene` (vertex index pairs).
    pub joints: Vec<(usize, usize)>,
    /// The table's height, for the `table` frame of `/tf` (m).
    pub table_height: f64,
    /// Writer options.
    pub writer: LogWriterOptions,
}

impl RecorderConfig {
    /// Defaults for `out`: flush every 500 ms, queue 8192, 2 cm EE.
    pub fn new(out: PathBuf) -> Self {
        RecorderConfig {
            out,
            metadata: RunMetadata::default(),
            flush_every: Duration::from_millis(500),
            queue: 8192,
            duration: None,
            ee_radius: 0.02,
            joints: Vec::new(),
            table_height: 0.0,
            writer: LogWriterOptions::default(),
        }
    }
}

/// The recorder could not run.
#[derive(Debug)]
pub enum RecorderError {
    /// A service could not be opened.
    Open(OpenError),
    /// The log could not be written.
    Write(knead_log::WriteError),
    /// The wait loop failed.
    Wait(knead_bus::WaitError),
}

impl std::fmt::Display for RecorderError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RecorderError::Open(e) => write!(f, "{e}"),
            RecorderError::Write(e) => write!(f, "{e}"),
            RecorderError::Wait(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for RecorderError {}

enum ToWriter {
    Block {
        kind: BlockKind,
        recv_ns: u64,
        buf: Vec<u8>,
    },
    Flush,
    Finish(BTreeMap<String, String>),
}

/// One subscriber, type-erased.
trait Tap {
    fn kind(&self) -> BlockKind;
    fn wakeable(&self) -> &dyn Wakeable;
    /// Hands every buffered sample's bytes and receive stamp to `sink`.
    fn drain(&self, sink: &mut dyn FnMut(&[u8], u64));
}

struct TypedTap<B: Block>(BlockKind, Subscriber<B>);

impl<B: Block> Tap for TypedTap<B> {
    fn kind(&self) -> BlockKind {
        self.0
    }
    fn wakeable(&self) -> &dyn Wakeable {
        &self.1
    }
    fn drain(&self, sink: &mut dyn FnMut(&[u8], u64)) {
        while let Ok(Some(sample)) = self.1.receive() {
            sink(as_bytes::<B>(&sample), sample.recv_ns);
        }
    }
}

/// A subscriber on every block service.
pub struct Taps(Vec<Box<dyn Tap>>);

/// Opens a subscriber on every block service. Once this returns, the services exist: the
/// recorder is ready.
pub fn open_taps(node: &BusNode) -> Result<Taps, RecorderError> {
    open_taps_with(node, None)
}

/// Opens a subscriber on every block service keeping `buffer` samples each (at most the
/// service's QoS allows): for a consumer that may lose samples, such as a live viewer, which
/// counts what it lost by the sequence numbers and takes nothing from the recorder's own.
pub fn open_taps_buffered(node: &BusNode, buffer: usize) -> Result<Taps, RecorderError> {
    open_taps_with(node, Some(buffer))
}

fn open_taps_with(node: &BusNode, buffer: Option<usize>) -> Result<Taps, RecorderError> {
    let mut taps: Vec<Box<dyn Tap>> = Vec::new();
    for kind in BlockKind::ALL {
        with_block!(kind, B => {
            let builder = node.subscriber::<B>().on_service(kind.service());
            let builder = match buffer {
                Some(n) => builder.buffer(n.min(kind.qos().buffer)),
                None => builder.every_sample(),
            };
            let sub = builder.create().map_err(RecorderError::Open)?;
            taps.push(Box::new(TypedTap(kind, sub)));
        });
    }
    Ok(Taps(taps))
}

impl Taps {
    /// Hands every buffered sample of every service to `sink(kind, bytes, recv_ns)`.
    pub fn drain_all(&self, mut sink: impl FnMut(BlockKind, &[u8], u64)) {
        for tap in &self.0 {
            let kind = tap.kind();
            tap.drain(&mut |bytes, recv_ns| sink(kind, bytes, recv_ns));
        }
    }
}

/// Records until SIGINT/SIGTERM (or `config.duration`), then finishes the file.
pub fn run(node: &BusNode, config: RecorderConfig) -> Result<RecorderStats, RecorderError> {
    let taps = open_taps(node)?;
    record(node, taps, config)
}

/// Records from already opened taps (see [`open_taps`]).
pub fn record(
    node: &BusNode,
    taps: Taps,
    config: RecorderConfig,
) -> Result<RecorderStats, RecorderError> {
    let taps = taps.0;
    let (to_writer, from_main) = bounded::<ToWriter>(config.queue);
    let (free_tx, free_rx) = unbounded::<(BlockKind, Vec<u8>)>();
    let (ready_tx, ready_rx) = bounded::<Result<(), knead_log::WriteError>>(1);
    let writer_config = config.clone();
    let writer = thread::Builder::new()
        .name("mcap-writer".into())
        .spawn(move || writer_thread(writer_config, from_main, free_tx, ready_tx))
        .expect("spawn writer thread");
    match ready_rx.recv() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => {
            let _ = writer.join();
            return Err(RecorderError::Write(e));
        }
        Err(_) => panic!("writer thread died before opening the file"),
    }

    let started = Instant::now();
    let mut stats = RecorderStats::default();
    let mut pools: [Vec<Vec<u8>>; BlockKind::ALL.len()] = Default::default();
    let mut forward = |tap: &dyn Tap, stats: &mut RecorderStats| {
        let kind = tap.kind();
        tap.drain(&mut |bytes, recv_ns| {
            let seq = u64::from_le_bytes(bytes[0..8].try_into().expect("header"));
            stats.topics[kind as usize].saw(seq);
            while let Ok((k, buf)) = free_rx.try_recv() {
                pools[k as usize].push(buf);
            }
            let mut buf = pools[kind as usize]
                .pop()
                .unwrap_or_else(|| Vec::with_capacity(kind.size()));
            buf.clear();
            buf.extend_from_slice(bytes);
            // Blocks only when the writer is a whole queue behind; producers are unaffected.
            let _ = to_writer.send(ToWriter::Block { kind, recv_ns, buf });
        });
    };

    let mut wait = WaitLoop::new().interval(config.flush_every);
    for tap in &taps {
        wait.attach(tap.wakeable());
    }
    let mut last_flush = Instant::now();
    let mut last_discovery: Option<Instant> = None;
    let mut reported: Vec<String> = Vec::new();
    let result = wait.run(|wake| {
        if last_discovery.is_none_or(|t| t.elapsed() >= DISCOVERY_PERIOD) {
            last_discovery = Some(Instant::now());
            for unknown in unknown_services(node, &reported) {
                eprintln!(
                    "knead-recorder: service `{unknown}` carries no block this recorder knows; \
                     it is not recorded (is it from a newer build?)"
                );
                reported.push(unknown);
            }
        }
        match wake {
            Wake::Data(i) => forward(taps[i].as_ref(), &mut stats),
            Wake::Tick | Wake::Deadline(_) => {}
        }
        if last_flush.elapsed() >= config.flush_every {
            last_flush = Instant::now();
            let _ = to_writer.send(ToWriter::Flush);
        }
        match config.duration {
            Some(d) if started.elapsed() >= d => Flow::Stop,
            _ if node.termination_requested() => Flow::Stop,
            _ => Flow::Continue,
        }
    });
    // Whatever arrived before the stop is still written.
    for tap in &taps {
        forward(tap.as_ref(), &mut stats);
    }
    stats.seconds = started.elapsed().as_secs_f64();
    let mut summary = BTreeMap::new();
    summary.insert("stats".to_string(), stats.to_json().to_string());
    let _ = to_writer.send(ToWriter::Finish(summary));
    drop(to_writer);
    let writer_result = writer.join().expect("writer thread panicked");
    let scene_messages = writer_result.map_err(RecorderError::Write)?;
    stats.scene_messages = scene_messages;
    result.map_err(RecorderError::Wait)?;
    Ok(stats)
}

/// How often the recorder looks for knead services it cannot record.
const DISCOVERY_PERIOD: Duration = Duration::from_secs(5);

/// Services under `knead/` that are no known block's, not yet in `reported`.
fn unknown_services(node: &BusNode, reported: &[String]) -> Vec<String> {
    let known: Vec<String> = BlockKind::ALL
        .iter()
        .map(|k| knead_bus::service_name(k.service()))
        .collect();
    knead_bus::list_services(node.config())
        .into_iter()
        .filter(|s| !known.contains(s) && !reported.contains(s))
        .collect()
}

fn writer_thread(
    config: RecorderConfig,
    input: Receiver<ToWriter>,
    free: Sender<(BlockKind, Vec<u8>)>,
    ready: Sender<Result<(), knead_log::WriteError>>,
) -> Result<u64, knead_log::WriteError> {
    let mut log = match LogWriter::create(&config.out, &config.metadata, &config.writer) {
        Ok(log) => {
            let _ = ready.send(Ok(()));
            log
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return Ok(0);
        }
    };
    let mut views = Views::new(
        config.ee_radius,
        config.joints.clone(),
        config.table_height,
        config.metadata.monotonic_to_unix_ns,
    );
    // The fixed frames first, so the root is known before anything is placed in it.
    let now = knead_bus::clock::monotonic_ns();
    log.write_view(ViewChannel::Tf, views.tf_now(now), 0, now, now)?;
    let mut finish_meta = None;
    for msg in input.iter() {
        match msg {
            ToWriter::Block { kind, recv_ns, buf } => {
                log.write_block(kind, &buf, recv_ns)?;
                views.observe(kind, &buf, |channel, cdr, seq, stamp| {
                    log.write_view(channel, cdr, seq, stamp, recv_ns)
                })?;
                let _ = free.send((kind, buf));
            }
            ToWriter::Flush => log.flush()?,
            ToWriter::Finish(meta) => finish_meta = Some(meta),
        }
    }
    if let Some(meta) = finish_meta {
        log.write_metadata("knead.recorder", meta)?;
    }
    let written = views.scene_updates() as u64;
    log.finish()?;
    Ok(written)
}
