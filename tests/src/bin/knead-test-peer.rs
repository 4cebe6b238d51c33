//! A peer process for the integration tests.
//!
//! - `publish-pattern COUNT SUBSCRIBERS [PERIOD_US [BATCH]]`: waits until every block service
//!   has SUBSCRIBERS subscribers, then publishes COUNT samples of every block kind, each filled
//!   with the test pattern, PERIOD_US apart (default 0), and prints `done`. With BATCH > 0 it
//!   prints `sent K` after every BATCH rounds and waits for a line on stdin before going on:
//!   flow control, so a subscriber that drains between batches loses nothing however loaded
//!   the machine is (BATCH no deeper than the shallowest service buffer).
//! - `publish-until-killed PERIOD_US`: publishes the pattern on every kind until killed.
//! - `fake-layout`: creates `knead/robot/state` with a wrong layout hash and holds it.
//! - `open-files PATH…`: opens each file for reading and for writing (no bus node), prints
//!   `opened PATH (write: …)` for each that opens and `tried N`.
//!
//! The bus prefix comes from `KNEAD_BUS_PREFIX`.

use std::io::Write;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use iceoryx2::service::attribute::{AttributeKey, AttributeValue};
use knead_blocks::testing::fill_pattern;
use knead_blocks::{BlockKind, RobotState, with_block};
use knead_bus::{BusNode, LAYOUT_HASH_KEY};

trait PatternPublisher {
    fn send(&mut self) -> u64;
    fn subscribers(&self) -> usize;
}

impl<B: knead_blocks::Block> PatternPublisher for (BlockKind, knead_bus::Publisher<B>) {
    fn send(&mut self) -> u64 {
        let kind = self.0;
        self.1
            .publish(|b| {
                // SAFETY: the slice covers exactly this block, which has no padding.
                let raw = unsafe {
                    core::slice::from_raw_parts_mut(b as *mut B as *mut u8, size_of::<B>())
                };
                fill_pattern(kind, raw);
            })
            .expect("publish")
            .seq
    }
    fn subscribers(&self) -> usize {
        self.1.subscriber_count()
    }
}

fn publishers(node: &BusNode) -> Vec<Box<dyn PatternPublisher>> {
    BlockKind::ALL
        .into_iter()
        .map(|kind| {
            with_block!(kind, B => {
                let p = node
                    .publisher::<B>()
                    .on_service(kind.service())
                    .create()
                    .expect("publisher");
                Box::new((kind, p)) as Box<dyn PatternPublisher>
            })
        })
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("open-files") {
        // Another user's view of the files behind a service: try each for reading and for
        // writing; print `opened PATH` for any that opens, then `tried N`.
        for path in &args[1..] {
            for write in [false, true] {
                let opened = std::fs::OpenOptions::new()
                    .read(!write)
                    .write(write)
                    .open(path);
                if opened.is_ok() {
                    println!("opened {path} (write: {write})");
                }
            }
        }
        println!("tried {}", args.len() - 1);
        return;
    }
    let node = match BusNode::create("knead-test-peer") {
        Ok(n) => n,
        Err(e) => {
            // Another user may not even create a node on this bus.
            println!("refused: {e}");
            return;
        }
    };
    match args.first().map(String::as_str) {
        Some("publish-pattern") => {
            let count: u64 = args[1].parse().expect("COUNT");
            let subscribers: usize = args[2].parse().expect("SUBSCRIBERS");
            let period =
                Duration::from_micros(args.get(3).map_or(0, |a| a.parse().expect("PERIOD_US")));
            let batch: u64 = args.get(4).map_or(0, |a| a.parse().expect("BATCH"));
            let mut pubs = publishers(&node);
            let start = Instant::now();
            while pubs.iter().any(|p| p.subscribers() < subscribers) {
                assert!(
                    start.elapsed() < Duration::from_secs(20),
                    "subscribers never came"
                );
                std::thread::sleep(Duration::from_millis(5));
            }
            for round in 1..=count {
                for p in pubs.iter_mut() {
                    p.send();
                }
                std::thread::sleep(period);
                if batch > 0 && round % batch == 0 && round < count {
                    println!("sent {round}");
                    let _ = std::io::stdout().flush();
                    let mut ack = String::new();
                    std::io::stdin().read_line(&mut ack).expect("ack on stdin");
                }
            }
            println!("done");
        }
        Some("publish-until-killed") => {
            let period = Duration::from_micros(args[1].parse().expect("PERIOD_US"));
            let mut pubs = publishers(&node);
            println!("ready");
            let _ = std::io::stdout().flush();
            loop {
                for p in pubs.iter_mut() {
                    p.send();
                }
                std::thread::sleep(period);
            }
        }
        Some("fake-layout") => {
            let key = AttributeKey::new(LAYOUT_HASH_KEY.as_bytes()).unwrap();
            let value = AttributeValue::new(b"0123456789abcdef").unwrap();
            let _service = node
                .raw()
                .service_builder(&ServiceName::new("knead/robot/state").unwrap())
                .publish_subscribe::<RobotState>()
                .create_with_attributes(&AttributeSpecifier::new().define(&key, &value).unwrap())
                .expect("create service");
            println!("ready");
            let _ = std::io::stdout().flush();
            std::thread::sleep(Duration::from_secs(30));
        }
        Some("open-command") => {
            // Another user's view of the bus: try to subscribe to and publish robot/command.
            let sub = node.subscriber::<knead_blocks::RobotCommand>().create();
            let publ = node.publisher::<knead_blocks::RobotCommand>().create();
            match (sub, publ) {
                (Err(a), Err(b)) => println!("refused: {a}; {b}"),
                (s, p) => println!("opened: subscriber {}, publisher {}", s.is_ok(), p.is_ok()),
            }
        }
        Some("exit-after") => {
            // A process for the launcher's tests: runs MS milliseconds, exits with CODE.
            let ms: u64 = args[1].parse().expect("MS");
            let code: i32 = args[2].parse().expect("CODE");
            std::thread::sleep(Duration::from_millis(ms));
            std::process::exit(code);
        }
        Some("wait-signal") => {
            // Runs until SIGINT/SIGTERM, then appends NAME to FILE (the launcher's stop order).
            let name = &args[1];
            let file = &args[2];
            while node.sleep(Duration::from_millis(10)) {}
            let mut f = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(file)
                .expect("order file");
            writeln!(f, "{name}").expect("write");
        }
        _ => {
            eprintln!(
                "usage: knead-test-peer publish-pattern COUNT SUBSCRIBERS [PERIOD_US] | publish-until-killed PERIOD_US | fake-layout | exit-after MS CODE | wait-signal NAME FILE"
            );
            std::process::exit(2);
        }
    }
}
