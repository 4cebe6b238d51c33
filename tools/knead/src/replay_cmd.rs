//! `knead replay FILE.mcap`: republishes the recorded block samples onto their services with
//! the recorded spacing (`--speed`, `--no-sleep`), a time window (`--start`/`--end`, seconds
//! from the first sample), a topic filter and `--loop`. Each replayed sample keeps its
//! sequence number, carries `HEADER_FLAG_REPLAYED` and its recorded publish stamp in
//! `original_stamp_ns`, and gets the replay's own publish stamp — so latency measured on the
//! replay is the replay's. `--lockstep SERVICE` waits, after each sample a consumer takes as its
//! input, for that consumer's next output (e.g. `--lockstep plan` feeds a fresh planner one
//! estimate at a time), so a replay into a stage is deterministic.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use knead_blocks::{BlockKind, HEADER_FLAG_REPLAYED, with_block};
use knead_bus::{BusNode, Publisher, Subscriber};

use crate::CliError;

/// `knead replay` arguments.
#[derive(clap::Args, Debug)]
pub struct ReplayArgs {
    /// The recording.
    file: PathBuf,
    /// Playback speed (2 = twice as fast).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Start over at the end, until interrupted.
    #[arg(long = "loop")]
    repeat: bool,
    /// Only these services, e.g. `robot/state,estimate/deformable`.
    #[arg(long, value_delimiter = ',')]
    topics: Vec<String>,
    /// Skip the first S seconds of the recording.
    #[arg(long)]
    start: Option<f64>,
    /// Stop at S seconds into the recording.
    #[arg(long)]
    end: Option<f64>,
    /// As fast as possible.
    #[arg(long)]
    no_sleep: bool,
    /// Wait for this consumer's output after each of its inputs (e.g. `plan`).
    #[arg(long)]
    lockstep: Option<String>,
    /// Wall-clock limit of one lockstep wait (ms).
    #[arg(long, default_value_t = 5000)]
    lockstep_timeout_ms: u64,
    /// Keep the publishers this long after the last sample (ms): a subscriber reads samples out
    /// of the publisher's shared memory, so they vanish with it.
    #[arg(long, default_value_t = 1000)]
    linger_ms: u64,
}

/// A publisher of any block kind that copies recorded bytes in.
trait Republish {
    fn republish(&mut self, body: &[u8]) -> Result<(), String>;
}

impl<B: knead_blocks::Block> Republish for Publisher<B> {
    fn republish(&mut self, body: &[u8]) -> Result<(), String> {
        self.publish_keep_seq(|dst| {
            let bytes = knead_blocks::from_bytes::<B>(body).expect("sized by the reader");
            *dst = *bytes;
            let h = dst.header_mut();
            h.original_stamp_ns = h.stamp_ns;
            h.flags |= HEADER_FLAG_REPLAYED;
        })
        .map(|_| ())
        .map_err(|e| e.to_string())
    }
}

/// A subscriber of any kind, counting new samples.
trait Watch {
    fn drain(&self) -> usize;
}

impl<B: knead_blocks::Block> Watch for Subscriber<B> {
    fn drain(&self) -> usize {
        std::iter::from_fn(|| self.receive().ok().flatten()).count()
    }
}

/// The input whose arrival makes `consumer` produce one output.
fn trigger(consumer: BlockKind) -> Option<BlockKind> {
    match consumer {
        BlockKind::Plan => Some(BlockKind::DeformableState),
        BlockKind::DeformableState => Some(BlockKind::PointCloud),
        BlockKind::RobotCommand | BlockKind::BridgeStatus => Some(BlockKind::RobotState),
        _ => None,
    }
}

fn kind_of(name: &str) -> Option<BlockKind> {
    let name = name
        .trim()
        .trim_start_matches("/knead/")
        .trim_start_matches('/');
    BlockKind::ALL.into_iter().find(|k| k.service() == name)
}

pub fn run(args: ReplayArgs) -> Result<(), CliError> {
    if !(args.speed.is_finite() && args.speed > 0.0) {
        return Err(CliError::input(format!(
            "--speed: expected a positive factor, got {}",
            args.speed
        )));
    }
    let mut selected = Vec::new();
    for t in &args.topics {
        selected.push(kind_of(t).ok_or_else(|| {
            CliError::input(format!(
                "--topics: `{t}` is not a knead service (robot/state, robot/command, camera/points, estimate/deformable, plan, bridge/status, sim/truth)"
            ))
        })?);
    }
    let lockstep = match &args.lockstep {
        Some(c) => {
            let k = kind_of(c).ok_or_else(|| {
                CliError::input(format!("--lockstep: `{c}` is not a knead service"))
            })?;
            let t = trigger(k).ok_or_else(|| {
                CliError::input(format!(
                    "--lockstep: `{c}` is no stage's output with one input"
                ))
            })?;
            Some((k, t))
        }
        None => None,
    };
    let node = BusNode::create("knead-replay").map_err(|e| CliError::input(e.to_string()))?;
    let mut publishers: Vec<Option<Box<dyn Republish>>> =
        (0..BlockKind::ALL.len()).map(|_| None).collect();
    let watch: Option<Box<dyn Watch>> = match lockstep {
        Some((k, _)) => Some(
            with_block!(k, B => Box::new(node.subscriber::<B>().on_service(k.service()).every_sample().create().map_err(|e| CliError::input(e.to_string()))?) as Box<dyn Watch>),
        ),
        None => None,
    };
    let timeout = Duration::from_millis(args.lockstep_timeout_ms);
    let mut counts = vec![0u64; BlockKind::ALL.len()];
    let mut lockstep_timeouts = 0u64;
    let mut failure: Option<String> = None;
    loop {
        let mut t0_log: Option<u64> = None;
        let wall0 = Instant::now();
        let scan = knead_log::read_blocks(&args.file, |s| {
            if failure.is_some() || node.termination_requested() {
                return;
            }
            if !selected.is_empty() && !selected.contains(&s.kind) {
                return;
            }
            if lockstep.is_some_and(|(k, _)| k == s.kind) {
                return; // never replay the consumer's own output into it
            }
            let t_log = s.log_time.saturating_sub(*t0_log.get_or_insert(s.log_time)) as f64 * 1e-9;
            if args.start.is_some_and(|a| t_log < a) || args.end.is_some_and(|e| t_log > e) {
                return;
            }
            if !args.no_sleep && lockstep.is_none() {
                let due = Duration::from_secs_f64((t_log - args.start.unwrap_or(0.0)).max(0.0) / args.speed);
                if let Some(wait) = due.checked_sub(wall0.elapsed()) {
                    std::thread::sleep(wait);
                }
            }
            let slot = &mut publishers[s.kind as usize];
            if slot.is_none() {
                match with_block!(s.kind, B => node.publisher::<B>().on_service(s.kind.service()).create().map(|p| Box::new(p) as Box<dyn Republish>)) {
                    Ok(p) => *slot = Some(p),
                    Err(e) => {
                        failure = Some(e.to_string());
                        return;
                    }
                }
            }
            if let Some(w) = &watch {
                w.drain();
            }
            if let Err(e) = slot.as_mut().expect("created").republish(s.body) {
                failure = Some(e);
                return;
            }
            counts[s.kind as usize] += 1;
            if let (Some((_, trig)), Some(w)) = (lockstep, &watch)
                && trig == s.kind
            {
                let start = Instant::now();
                while w.drain() == 0 {
                    if start.elapsed() > timeout || node.termination_requested() {
                        lockstep_timeouts += 1;
                        break;
                    }
                    std::thread::sleep(Duration::from_micros(100));
                }
            }
        })
        .map_err(|e| CliError::input(e.to_string()))?;
        if let Some(e) = failure {
            return Err(CliError::input(e));
        }
        let replayed: u64 = counts.iter().sum();
        if !scan.end.is_complete() {
            if replayed == 0 {
                let filtered = !selected.is_empty() || args.start.is_some() || args.end.is_some();
                return Err(CliError::input(format!(
                    "{}: nothing to replay: the file is {}{}",
                    args.file.display(),
                    scan.end,
                    if filtered {
                        ", and no block before it matches the selection"
                    } else {
                        " before any block"
                    }
                )));
            }
            eprintln!(
                "knead replay: {}: the file is {}; replayed the {replayed} blocks before it",
                args.file.display(),
                scan.end
            );
        } else if replayed == 0 {
            return Err(CliError::input(format!(
                "{}: nothing to replay: no block{} in the file",
                args.file.display(),
                if selected.is_empty() && args.start.is_none() && args.end.is_none() {
                    ""
                } else {
                    " matches the selection"
                }
            )));
        }
        if !args.repeat || node.termination_requested() {
            break;
        }
    }
    if !node.termination_requested() {
        node.sleep(Duration::from_millis(args.linger_ms));
    }
    for kind in BlockKind::ALL {
        if counts[kind as usize] > 0 {
            println!("{:<24} {:>8}", kind.topic(), counts[kind as usize]);
        }
    }
    if lockstep_timeouts > 0 {
        println!("lockstep waits that timed out: {lockstep_timeouts}");
    }
    Ok(())
}
