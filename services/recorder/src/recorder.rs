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
use knead_blocks::{
    Block, BlockKind, DeformableState, Plan, PointCloud, RobotState, as_bytes, from_bytes,
    with_block,
};
use knead_bus::{BusNode, Flow, OpenError, Subscriber, WaitLoop, Wake, Wakeable};
use knead_log::{
    LogWriter, LogWriterOptions, RunMetadata, SceneFrame, ViewChannel, encode_scene_update,
};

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
    let mut taps: Vec<Box<dyn Tap>> = Vec::new();
    for kind in BlockKind::ALL {
        with_block!(kind, B => {
            let sub = node
                .subscriber::<B>()
                .on_service(kind.service())
                .every_sample()
                .create()
                .map_err(RecorderError::Open)?;
            taps.push(Box::new(TypedTap(kind, sub)));
        });
    }
    Ok(Taps(taps))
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
    let mut scene = SceneState::new(
        config.ee_radius,
        config.joints.clone(),
        config.metadata.monotonic_to_unix_ns,
    );
    let mut frames = FrameState::new(config.table_height, config.metadata.monotonic_to_unix_ns);
    // The fixed frames first, so the root is known before anything is placed in it.
    let now = knead_bus::clock::monotonic_ns();
    frames.encode_tf(now);
    log.write_view(ViewChannel::Tf, &frames.tf, 0, now, now)?;
    let mut finish_meta = None;
    for msg in input.iter() {
        match msg {
            ToWriter::Block { kind, recv_ns, buf } => {
                log.write_block(kind, &buf, recv_ns)?;
                if let Some((stamp, seq)) = scene.observe(kind, &buf) {
                    log.write_scene(scene.encoded(), seq, stamp, recv_ns)?;
                }
                if let Some((stamp, seq)) = frames.observe(kind, &buf) {
                    log.write_view(ViewChannel::Tf, &frames.tf, seq, stamp, recv_ns)?;
                    log.write_view(ViewChannel::Dough, &frames.dough, seq, stamp, recv_ns)?;
                    if !frames.surface.is_empty() {
                        log.write_view(ViewChannel::Surface, &frames.surface, seq, stamp, recv_ns)?;
                    }
                }
                let _ = free.send((kind, buf));
            }
            ToWriter::Flush => log.flush()?,
            ToWriter::Finish(meta) => finish_meta = Some(meta),
        }
    }
    if let Some(meta) = finish_meta {
        log.write_metadata("knead.recorder", meta)?;
    }
    let written = scene.seq as u64;
    log.finish()?;
    Ok(written)
}

/// The frames of `/tf`, the particles of `/dough` and the judge's `/judge/surface`, one of
/// each per `sim/particles` frame:
/// the EE at its latest reported position, the camera at the pose its latest depth cloud
/// carries (absent until one came), the table at its height, the network at the world's
/// origin (its vertices are world coordinates).
struct FrameState {
    table_height: f64,
    offset_ns: i128,
    ee: Option<[f64; 3]>,
    camera: Option<[f64; 7]>,
    points: Vec<f64>,
    heights: knead_judge::HeightMap,
    tf: Vec<u8>,
    dough: Vec<u8>,
    surface: Vec<u8>,
    seq: u32,
}

impl FrameState {
    fn new(table_height: f64, offset_ns: i128) -> Self {
        Self {
            table_height,
            offset_ns,
            ee: None,
            camera: None,
            points: Vec::new(),
            heights: knead_judge::HeightMap::default(),
            tf: Vec::new(),
            dough: Vec::new(),
            surface: Vec::new(),
            seq: 0,
        }
    }

    /// Encodes `/tf` at `stamp_ns` (CLOCK_MONOTONIC) from what is known now.
    fn encode_tf(&mut self, stamp_ns: u64) {
        use knead_log::foxglove::frames;
        let unix_ns = (stamp_ns as i128 + self.offset_ns).max(0) as u64;
        let world = knead_log::scene::WORLD_FRAME;
        let identity = [0.0, 0.0, 0.0, 1.0];
        let mut transforms = [knead_log::Transform {
            parent: world,
            child: frames::TABLE,
            translation: [0.0, 0.0, self.table_height],
            rotation: identity,
        }; 4];
        transforms[1] = knead_log::Transform {
            child: frames::NETWORK,
            translation: [0.0; 3],
            ..transforms[0]
        };
        let mut len = 2;
        if let Some(ee) = self.ee {
            transforms[len] = knead_log::Transform {
                child: frames::EE,
                translation: ee,
                ..transforms[0]
            };
            len += 1;
        }
        if let Some(p) = self.camera {
            transforms[len] = knead_log::Transform {
                child: frames::CAMERA,
                translation: [p[0], p[1], p[2]],
                rotation: [p[3], p[4], p[5], p[6]],
                ..transforms[0]
            };
            len += 1;
        }
        knead_log::encode_frame_transforms(&mut self.tf, unix_ns, &transforms[..len]);
    }

    /// Updates from a sample; returns (stamp, seq) when `/tf` and `/dough` were encoded.
    fn observe(&mut self, kind: BlockKind, bytes: &[u8]) -> Option<(u64, u32)> {
        match kind {
            BlockKind::RobotState => {
                self.ee = ee_position(bytes).filter(|p| p.iter().all(|v| v.is_finite()));
                None
            }
            BlockKind::PointCloud => {
                // Read in place: a cloud is 768 kB, copied only where it must be.
                let mode = u64_at(bytes, core::mem::offset_of!(PointCloud, mode))?;
                let at = core::mem::offset_of!(PointCloud, camera_pose);
                let mut pose = [0.0; 7];
                for (i, v) in pose.iter_mut().enumerate() {
                    *v = f64_at(bytes, at + 8 * i)?;
                }
                if mode == knead_blocks::perception::cloud_mode::DEPTH
                    && pose.iter().all(|v| v.is_finite())
                {
                    self.camera = Some(pose);
                }
                None
            }
            BlockKind::SimParticles => {
                let stamp_ns = u64_at(
                    bytes,
                    core::mem::offset_of!(PointCloud, header)
                        + core::mem::offset_of!(knead_blocks::Header, stamp_ns),
                )?;
                let count = u64_at(bytes, core::mem::offset_of!(PointCloud, count))?;
                let n = (count as usize).min(knead_blocks::MAX_POINTS);
                let at = core::mem::offset_of!(PointCloud, points);
                let unix_ns = (stamp_ns as i128 + self.offset_ns).max(0) as u64;
                self.points.clear();
                for i in 0..3 * n {
                    self.points.push(f64_at(bytes, at + 8 * i)?);
                }
                knead_log::encode_point_cloud(
                    &mut self.dough,
                    unix_ns,
                    knead_log::scene::WORLD_FRAME,
                    &self.points,
                );
                self.encode_tf(stamp_ns);
                let m = knead_judge::flatten_metrics(
                    &self.points,
                    self.table_height,
                    &mut self.heights,
                );
                // A cloud that is no dough on a table (NaN measures) gets no surface message.
                self.surface.clear();
                if m.p90.is_finite() {
                    knead_log::encode_top_surface(
                        &mut self.surface,
                        unix_ns,
                        m.p50,
                        m.p90,
                        m.max,
                        m.footprint,
                    );
                }
                self.seq += 1;
                Some((stamp_ns, self.seq))
            }
            _ => None,
        }
    }
}

fn u64_at(bytes: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(bytes.get(at..at + 8)?.try_into().ok()?))
}

fn f64_at(bytes: &[u8], at: usize) -> Option<f64> {
    u64_at(bytes, at).map(f64::from_bits)
}

/// A `robot/state` sample's EE position, read in place.
fn ee_position(bytes: &[u8]) -> Option<[f64; 3]> {
    let at = core::mem::offset_of!(RobotState, ee_position);
    Some([
        f64_at(bytes, at)?,
        f64_at(bytes, at + 8)?,
        f64_at(bytes, at + 16)?,
    ])
}

/// Latest EE position and plan path; a `/scene` update per estimate.
struct SceneState {
    ee_radius: f64,
    offset_ns: i128,
    joints: Vec<(usize, usize)>,
    ee: Option<[f64; 3]>,
    plan_path: Vec<[f64; 3]>,
    candidates: Vec<([f64; 3], f64)>,
    chosen: Option<usize>,
    /// The planner's mode and the reason it entered it (a plan says KEPT while it stays).
    mode: String,
    reason: u64,
    vertices: Vec<[f64; 3]>,
    buf: Vec<u8>,
    seq: u32,
}

impl SceneState {
    fn new(ee_radius: f64, joints: Vec<(usize, usize)>, offset_ns: i128) -> Self {
        SceneState {
            ee_radius,
            offset_ns,
            joints,
            ee: None,
            plan_path: Vec::new(),
            candidates: Vec::new(),
            chosen: None,
            mode: String::new(),
            reason: knead_blocks::plan::plan_reason::KEPT,
            vertices: Vec::new(),
            buf: Vec::new(),
            seq: 0,
        }
    }

    /// Updates from a sample; returns (stamp, seq) when a scene update was encoded.
    fn observe(&mut self, kind: BlockKind, bytes: &[u8]) -> Option<(u64, u32)> {
        match kind {
            BlockKind::RobotState => {
                self.ee = ee_position(bytes);
                None
            }
            BlockKind::Plan => {
                let plan = from_bytes::<Plan>(bytes)?;
                let n = (plan.knot_count as usize).min(knead_blocks::MAX_HORIZON);
                self.plan_path.clear();
                self.plan_path.extend(
                    plan.ee_position[..3 * n]
                        .chunks_exact(3)
                        .map(|c| [c[0], c[1], c[2]]),
                );
                let c = (plan.candidate_count as usize).min(knead_blocks::capacity::MAX_CANDIDATES);
                self.candidates.clear();
                self.candidates.extend((0..c).map(|i| {
                    let p = &plan.candidate_positions[3 * i..3 * i + 3];
                    ([p[0], p[1], p[2]], plan.candidate_costs[i])
                }));
                self.chosen = (c > 0).then_some(plan.chosen_candidate as usize);
                if plan.mode_reason != knead_blocks::plan::plan_reason::KEPT {
                    self.reason = plan.mode_reason;
                }
                self.mode.clear();
                let modes = ["c3", "reposition", "retreat", "done"];
                self.mode.push_str(modes[(plan.mode as usize).min(3)]);
                self.mode.push_str(" (");
                self.mode
                    .push_str(knead_blocks::plan::plan_reason::name(self.reason));
                self.mode.push(')');
                None
            }
            BlockKind::DeformableState => {
                let est = from_bytes::<DeformableState>(bytes)?;
                let n = (est.vertex_count as usize).min(knead_blocks::MAX_VERTICES);
                self.vertices.clear();
                self.vertices.extend(
                    est.positions[..3 * n]
                        .chunks_exact(3)
                        .map(|c| [c[0], c[1], c[2]]),
                );
                self.seq += 1;
                let frame = SceneFrame {
                    vertices: &self.vertices,
                    joints: &self.joints,
                    ee: self.ee,
                    ee_radius: self.ee_radius,
                    plan_path: &self.plan_path,
                    candidates: &self.candidates,
                    chosen: self.chosen,
                    mode: &self.mode,
                };
                let unix_ns = (est.header.stamp_ns as i128 + self.offset_ns).max(0) as u64;
                encode_scene_update(&mut self.buf, unix_ns, &frame);
                Some((est.header.stamp_ns, self.seq))
            }
            _ => None,
        }
    }

    fn encoded(&self) -> &[u8] {
        &self.buf
    }
}
