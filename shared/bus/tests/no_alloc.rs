//! Allocation on the publish/receive path, counted by a global allocator.
//!
//! iceoryx2 0.10 allocates one small `Arc` per loaned sample (`ChunkMutSharedState::new` in
//! `loan_uninit`), inside the library. The wrapper must add nothing to that, and the receive
//! path must allocate nothing at all.

use iceoryx2::prelude::*;
use knead_blocks::{PointCloud, RobotState};
use knead_bus::{BusNode, bus_config_with_prefix};

#[global_allocator]
static GLOBAL: knead_alloc_count::CountingAllocator = knead_alloc_count::CountingAllocator;

fn allocations() -> u64 {
    knead_alloc_count::total()
}

const ROUNDS: u64 = 5000;

#[test]
fn the_wrapper_adds_no_allocation_and_receiving_allocates_none() {
    let prefix = format!("kt{}_noalloc_", std::process::id());
    struct Cleanup(String);
    impl Drop for Cleanup {
        fn drop(&mut self) {
            knead_bus::remove_bus_resources(&self.0);
        }
    }
    let _cleanup = Cleanup(prefix.clone());

    // Bare iceoryx2: what one loan + send costs inside the library.
    let raw = NodeBuilder::new()
        .config(&bus_config_with_prefix(&prefix))
        .create::<ipc::Service>()
        .unwrap();
    let bare_service = raw
        .service_builder(&ServiceName::new("bare/robot/state").unwrap())
        .publish_subscribe::<RobotState>()
        .open_or_create()
        .unwrap();
    let bare = bare_service.publisher_builder().create().unwrap();
    let bare_send = || {
        let mut s = bare.loan_uninit().unwrap();
        unsafe { core::ptr::write_bytes(s.payload_mut().as_mut_ptr(), 0, 1) };
        unsafe { s.assume_init() }.send().unwrap();
    };
    for _ in 0..100 {
        bare_send();
    }
    let a = allocations();
    for _ in 0..ROUNDS {
        bare_send();
    }
    let bare_per_send = (allocations() - a) as f64 / ROUNDS as f64;

    // The wrapper, publishing and receiving.
    let node = BusNode::create_on("noalloc", &prefix).unwrap();
    let mut states = node.publisher::<RobotState>().create().unwrap();
    let state_sub = node
        .subscriber::<RobotState>()
        .every_sample()
        .create()
        .unwrap();
    let mut clouds = node.publisher::<PointCloud>().create().unwrap();
    let cloud_sub = node.subscriber::<PointCloud>().create().unwrap();
    let mut publish = |i: u64| {
        states
            .publish(|s| {
                s.ee_orientation = [0.0, 0.0, 0.0, 1.0];
                s.ee_position[0] = i as f64;
            })
            .unwrap();
        clouds.publish(|c| c.count = i % 100).unwrap();
    };
    let receive = |i: u64| {
        let s = state_sub.receive().unwrap().unwrap();
        assert_eq!(s.ee_position[0], i as f64);
        drop(s);
        let c = cloud_sub.latest().unwrap().unwrap();
        assert_eq!(c.count, i % 100);
        state_sub.drain_notifications();
        cloud_sub.drain_notifications();
    };
    for i in 0..100 {
        publish(i);
        receive(i); // warm-up: connections are set up lazily
    }
    let (mut on_publish, mut on_receive) = (0, 0);
    for i in 100..100 + ROUNDS {
        let a = allocations();
        publish(i);
        let b = allocations();
        receive(i);
        on_receive += allocations() - b;
        on_publish += b - a;
    }
    let wrapper_per_send = on_publish as f64 / (2 * ROUNDS) as f64;
    eprintln!(
        "allocations per send: bare iceoryx2 {bare_per_send}, knead wrapper {wrapper_per_send}"
    );
    assert_eq!(on_receive, 0, "the receive path allocates nothing");
    assert_eq!(
        wrapper_per_send, bare_per_send,
        "the wrapper adds no allocation to iceoryx2's own"
    );
}
