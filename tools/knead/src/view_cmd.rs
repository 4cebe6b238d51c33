//! `knead view [--listen 127.0.0.1:8765] [--scene FILE]`: the live view. A process of its own
//! that subscribes to every block service and serves it over the Foxglove WebSocket protocol
//! (the `foxglove` SDK's server), with the view channels the recorder writes (`/scene`, `/tf`,
//! `/dough`, `/judge/surface`, the same bytes: `knead_log::Views`). Open it in Foxglove with
//! "Open connection" → `ws://127.0.0.1:8765`.
//!
//! It never slows the loop or the recorder: its subscribers are its own, shallow, on services
//! that overwrite the oldest sample rather than wait (a slow viewer loses its own samples,
//! counted from the sequence numbers, never one of the recorder's), and the server drops the
//! oldest of a slow client's backlog (`--backlog`). It binds the loopback address unless
//! `--listen` says otherwise.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use foxglove::{ChannelBuilder, PartialMetadata, RawChannel, Schema, WebSocketServer};
use knead_blocks::BlockKind;
use knead_bus::BusNode;
use knead_log::foxglove as fx;
use knead_log::{CDR_HEADER, ViewChannel, Views};

use crate::CliError;

/// `knead view` arguments.
#[derive(clap::Args, Debug)]
pub struct ViewArgs {
    /// Address the WebSocket server binds (loopback by default; `0.0.0.0:8765` to serve the
    /// network — an explicit choice).
    #[arg(long, default_value = "127.0.0.1:8765")]
    listen: String,
    /// Scene (the EE radius and the network's joints for `/scene`, the table for `/tf`).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Messages a slow client may have queued before its oldest are dropped.
    #[arg(long, default_value_t = 1024)]
    backlog: usize,
    /// Samples each subscriber keeps between two polls.
    #[arg(long, default_value_t = 64)]
    buffer: usize,
    /// Write the counts (served, lost) as JSON to this file at exit.
    #[arg(long)]
    stats_json: Option<PathBuf>,
}

fn channel(topic: &str, schema: &str, text: String) -> Result<Arc<RawChannel>, CliError> {
    ChannelBuilder::new(topic)
        .message_encoding("cdr")
        .schema(Schema::new(schema, "ros2msg", text.into_bytes()))
        .build_raw()
        .map_err(|e| CliError::input(format!("knead view: channel {topic}: {e}")))
}

pub fn run(args: ViewArgs) -> Result<(), CliError> {
    let addr: SocketAddr = args.listen.parse().map_err(|_| {
        CliError::input(format!(
            "--listen: expected HOST:PORT with an IP address (e.g. 127.0.0.1:8765), got `{}`",
            args.listen
        ))
    })?;
    if !(1..=1 << 20).contains(&args.backlog) || !(1..=4096).contains(&args.buffer) {
        return Err(CliError::input(format!(
            "--backlog 1 … 1048576 and --buffer 1 … 4096, got {} and {}",
            args.backlog, args.buffer
        )));
    }
    let (ee_radius, joints, table) = match &args.scene {
        Some(path) => {
            let s = knead_model::load_scene(path).map_err(|e| CliError::input(e.to_string()))?;
            (
                s.world.ee_radius,
                s.world.network.joints.iter().map(|j| (j.a, j.b)).collect(),
                s.spec.table.height,
            )
        }
        None => (0.02, Vec::new(), 0.0),
    };
    let offset = knead_bus::clock::monotonic_to_unix_offset_ns();
    let unix = |ns: u64| (ns as i128 + offset).max(0) as u64;
    let mut views = Views::new(ee_radius, joints, table, offset);

    let mut blocks = Vec::with_capacity(BlockKind::ALL.len());
    for kind in BlockKind::ALL {
        let info = kind.info();
        blocks.push(channel(&kind.topic(), &info.schema_name(), info.ros2msg())?);
    }
    let view_channels = [
        channel(
            knead_log::scene::SCENE_TOPIC,
            knead_log::scene::SCENE_SCHEMA_NAME,
            knead_log::scene::scene_update_schema(),
        )?,
        channel(
            fx::TF_TOPIC,
            fx::TF_SCHEMA_NAME,
            fx::frame_transforms_schema(),
        )?,
        channel(
            fx::DOUGH_TOPIC,
            fx::POINT_CLOUD_SCHEMA_NAME,
            fx::point_cloud_schema(),
        )?,
        channel(
            fx::SURFACE_TOPIC,
            fx::SURFACE_SCHEMA_NAME,
            fx::top_surface_schema(),
        )?,
    ];
    let node = BusNode::create("knead-view").map_err(|e| CliError::input(e.to_string()))?;
    let taps = knead_recorder::open_taps_buffered(&node, args.buffer)
        .map_err(|e| CliError::input(e.to_string()))?;
    let server = WebSocketServer::new()
        .name("knead")
        .bind(addr.ip().to_string(), addr.port())
        .message_backlog_size(args.backlog)
        .start_blocking()
        .map_err(|e| CliError::input(format!("--listen {addr}: {e}")))?;
    eprintln!(
        "knead view: serving {} channels on ws://{}:{}",
        blocks.len() + view_channels.len(),
        addr.ip(),
        server.port()
    );
    println!("ready ws://{}:{}", addr.ip(), server.port());

    let mut served = [0u64; BlockKind::ALL.len()];
    let mut lost = [0u64; BlockKind::ALL.len()];
    let mut last_seq = [0u64; BlockKind::ALL.len()];
    let mut view_served = [0u64; 4];
    let mut buf =
        Vec::with_capacity(BlockKind::ALL.iter().map(|k| k.size()).max().unwrap_or(0) + 4);
    let t0 = knead_bus::clock::monotonic_ns();
    view_channels[ViewChannel::Tf as usize]
        .log_with_meta(views.tf_now(t0), PartialMetadata::with_log_time(unix(t0)));
    loop {
        taps.drain_all(|kind, bytes, recv_ns| {
            let i = kind as usize;
            let seq = u64::from_le_bytes(bytes[0..8].try_into().expect("a header"));
            if last_seq[i] != 0 && seq > last_seq[i] + 1 {
                lost[i] += seq - last_seq[i] - 1;
            }
            last_seq[i] = seq;
            let ch = &blocks[i];
            if ch.has_sinks() {
                buf.clear();
                buf.extend_from_slice(&CDR_HEADER);
                buf.extend_from_slice(bytes);
                ch.log_with_meta(&buf, PartialMetadata::with_log_time(unix(recv_ns)));
                served[i] += 1;
            }
            let _ = views.observe(kind, bytes, |vc, cdr, _seq, stamp| {
                let ch = &view_channels[vc as usize];
                if ch.has_sinks() {
                    ch.log_with_meta(cdr, PartialMetadata::with_log_time(unix(stamp)));
                    view_served[vc as usize] += 1;
                }
                Ok::<(), ()>(())
            });
        });
        if !node.sleep(Duration::from_millis(1)) {
            break;
        }
    }
    let _ = server.stop();
    let mut per_topic = BTreeMap::new();
    for kind in BlockKind::ALL {
        let i = kind as usize;
        per_topic.insert(
            kind.topic(),
            serde_json::json!({ "served": served[i], "lost": lost[i] }),
        );
    }
    let lost_total: u64 = lost.iter().sum();
    eprintln!(
        "knead view: stopped; served {} block samples and {} view messages, lost {} samples to a slow view (none of the recorder's)",
        served.iter().sum::<u64>(),
        view_served.iter().sum::<u64>(),
        lost_total
    );
    if let Some(path) = &args.stats_json {
        let json = serde_json::json!({
            "topics": per_topic,
            "view_messages": view_served.iter().sum::<u64>(),
            "lost": lost_total,
        });
        std::fs::write(path, serde_json::to_string_pretty(&json).expect("JSON"))
            .map_err(|e| CliError::input(format!("{}: {e}", path.display())))?;
    }
    Ok(())
}
