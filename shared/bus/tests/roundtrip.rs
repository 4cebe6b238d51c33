//! In-process round trips: fields survive, sequence and stamps are set, the layout hash is
//! enforced, wait loops wake on data and on deadlines.

use core::time::Duration;

use iceoryx2::prelude::*;
use iceoryx2::service::attribute::{AttributeKey, AttributeValue};
use knead_blocks::{Message, Plan, PointCloud, RobotState};
use knead_bus::{BusNode, Flow, LAYOUT_HASH_KEY, OpenError, WaitExit, WaitLoop, Wake};

/// A private bus prefix whose resources are removed when the guard drops.
struct Bus(String);

impl Drop for Bus {
    fn drop(&mut self) {
        knead_bus::remove_bus_resources(&self.0);
    }
}

fn prefix(test: &str) -> Bus {
    Bus(format!("kt{}_{test}_", std::process::id()))
}

#[test]
fn fields_sequence_and_stamps_survive() {
    let bus = prefix("fields");
    let node = BusNode::create_on("roundtrip", &bus.0).unwrap();
    let mut publisher = node.publisher::<RobotState>().create().unwrap();
    let subscriber = node
        .subscriber::<RobotState>()
        .every_sample()
        .create()
        .unwrap();
    for i in 0..10 {
        publisher
            .publish(|s| {
                s.ee_orientation = [0.0, 0.0, 0.0, 1.0];
                s.ee_position = [i as f64, 2.0, 3.0];
                s.header.scene_time_ns = i * 1_000_000;
            })
            .unwrap();
    }
    for i in 0..10 {
        let s = subscriber.receive().unwrap().expect("sample");
        assert_eq!(s.header.seq, i as u64 + 1);
        assert_eq!(s.ee_position, [i as f64, 2.0, 3.0]);
        assert_eq!(s.header.scene_time_ns, i * 1_000_000);
        assert!(s.header.stamp_ns > 0 && s.recv_ns >= s.header.stamp_ns);
    }
    assert!(subscriber.receive().unwrap().is_none());
}

#[test]
fn large_blocks_are_written_in_place() {
    let bus = prefix("large");
    let node = BusNode::create_on("roundtrip", &bus.0).unwrap();
    let mut publisher = node.publisher::<PointCloud>().create().unwrap();
    let subscriber = node.subscriber::<PointCloud>().create().unwrap();
    publisher
        .publish(|c| {
            c.count = knead_blocks::MAX_POINTS as u64;
            for (i, p) in c.points.iter_mut().enumerate() {
                *p = i as f64;
            }
        })
        .unwrap();
    let c = subscriber.latest().unwrap().expect("cloud");
    assert_eq!(
        c.points[3 * knead_blocks::MAX_POINTS - 1],
        (3 * knead_blocks::MAX_POINTS - 1) as f64
    );
}

#[test]
fn a_different_layout_is_refused_naming_both_hashes() {
    let bus = prefix("layout");
    let node = BusNode::create_on("roundtrip", &bus.0).unwrap();
    // Another binary created knead/robot/state with a different layout hash.
    let key = AttributeKey::new(LAYOUT_HASH_KEY.as_bytes()).unwrap();
    let value = AttributeValue::new(b"00000000deadbeef").unwrap();
    let _other = node
        .raw()
        .service_builder(&ServiceName::new("knead/robot/state").unwrap())
        .publish_subscribe::<RobotState>()
        .create_with_attributes(&AttributeSpecifier::new().define(&key, &value).unwrap())
        .unwrap();
    let err = match node.subscriber::<RobotState>().create() {
        Err(e) => e,
        Ok(_) => panic!("a mismatched layout must be refused"),
    };
    match &err {
        OpenError::LayoutMismatch { theirs, ours, .. } => {
            assert_eq!(theirs, "00000000deadbeef");
            assert_eq!(
                ours,
                &format!("{:016x}", <RobotState as Message>::info().layout_hash())
            );
        }
        other => panic!("unexpected error {other}"),
    }
    let text = err.to_string();
    assert!(
        text.contains("00000000deadbeef") && text.contains("RobotState"),
        "{text}"
    );
}

#[test]
fn wait_loop_wakes_on_data_and_reports_silence() {
    let bus = prefix("wait");
    let p = bus.0.clone();
    let node = BusNode::create_on("roundtrip", &p).unwrap();
    let subscriber = node.subscriber::<Plan>().create().unwrap();
    let mut wait = WaitLoop::new();
    let plans = wait.attach_with_deadline(&subscriber, Duration::from_millis(30));
    let sender = std::thread::spawn(move || {
        let node = BusNode::create_on("sender", &p).unwrap();
        let mut publisher = node.publisher::<Plan>().create().unwrap();
        std::thread::sleep(Duration::from_millis(20));
        publisher.publish(|p| p.knot_count = 1).unwrap();
        std::thread::sleep(Duration::from_millis(200));
    });
    let (mut data, mut deadlines) = (0, 0);
    let exit = wait
        .run(|wake| {
            match wake {
                Wake::Data(i) if i == plans => {
                    while subscriber.receive().unwrap().is_some() {
                        data += 1;
                    }
                }
                Wake::Deadline(i) if i == plans => deadlines += 1,
                _ => {}
            }
            if data >= 1 && deadlines >= 1 {
                Flow::Stop
            } else {
                Flow::Continue
            }
        })
        .unwrap();
    sender.join().unwrap();
    assert_eq!(exit, WaitExit::Stopped);
    assert_eq!(data, 1);
    assert!(deadlines >= 1);
}
