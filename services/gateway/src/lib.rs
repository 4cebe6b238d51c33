//! knead-gateway: the process set split across two hosts. Each host runs one gateway on its
//! own bus; the two exchange named block services over zenoh as raw block bytes with the
//! block's layout hash and sequence number ([`wire`]), estimate their clock offset
//! ([`clock`]), and count every sample that did not make it (sequence gaps, refusals).
//!
//! A forwarded block is published on the receiving host with the producer's sequence number,
//! `HEADER_FLAG_FORWARDED` set, its stamps on the receiving host's clock and the producer's
//! publish stamp in `original_stamp_ns` ([`forward::to_local_clock`]), so `knead latency` on
//! either host's log shows the hop as its own stage and end-to-end figures span both hosts.
//!
//! ```no_run
//! let config = knead_gateway::config::load(std::path::Path::new("shared/launch/gateway-rt.toml"))
//!     .unwrap();
//! let stats = knead_gateway::run(&config, None).unwrap(); // until SIGINT/SIGTERM
//! println!("{stats}");
//! ```

pub mod clock;
pub mod config;
pub mod forward;
mod gateway;
pub mod stats;
pub mod wire;

pub use gateway::{GatewayError, run};
