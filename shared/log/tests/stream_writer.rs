//! knead's streaming MCAP writer, read back by the `mcap` crate's independent reader: every
//! message (channel, sequence, times, bytes) in order across many chunks, the summary's
//! schemas, channels, statistics and metadata index, and a flipped byte caught by the chunk
//! CRC.

use std::collections::BTreeMap;

use knead_log::stream_writer::StreamWriter;

fn write_log(messages: usize) -> Vec<u8> {
    let mut w = StreamWriter::new(Vec::new(), "ros2", "test", 4096, 1).unwrap();
    let s1 = w.add_schema("pkg/msg/A", "ros2msg", b"uint64 x").unwrap();
    let s2 = w.add_schema("pkg/msg/B", "ros2msg", b"float64 y").unwrap();
    let c1 = w.add_channel(s1, "/a", "cdr").unwrap();
    let c2 = w.add_channel(s2, "/b", "cdr").unwrap();
    let mut meta = BTreeMap::new();
    meta.insert("scene".to_string(), "flatten".to_string());
    w.write_metadata("knead", &meta).unwrap();
    for k in 0..messages {
        let ch = if k % 3 == 0 { c2 } else { c1 };
        let body: Vec<u8> = (0..(k % 200)).map(|i| (i + k) as u8).collect();
        w.write_message(
            ch,
            k as u32,
            1_000 + k as u64,
            900 + k as u64,
            &[0, 1, 0, 0],
            &body,
        )
        .unwrap();
        if k == messages / 2 {
            w.flush().unwrap();
        }
    }
    w.finish().unwrap()
}

#[test]
fn every_message_and_the_summary_read_back_with_the_mcap_crate() {
    let n = 3000;
    let bytes = write_log(n);
    let mut k = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let want_topic = if k % 3 == 0 { "/b" } else { "/a" };
        assert_eq!(m.channel.topic, want_topic);
        assert_eq!(m.sequence, k as u32);
        assert_eq!(m.log_time, 1_000 + k as u64);
        assert_eq!(m.publish_time, 900 + k as u64);
        let body: Vec<u8> = (0..(k % 200)).map(|i| (i + k) as u8).collect();
        assert_eq!(&m.data[..4], &[0, 1, 0, 0]);
        assert_eq!(&m.data[4..], &body[..]);
        k += 1;
    }
    assert_eq!(k, n, "every message, in order");
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let stats = summary.stats.expect("statistics");
    assert_eq!(stats.message_count, n as u64);
    assert_eq!(stats.channel_count, 2);
    assert_eq!(stats.schema_count, 2);
    assert_eq!(stats.metadata_count, 1);
    assert!(stats.chunk_count > 10, "{} chunks", stats.chunk_count);
    assert_eq!(stats.channel_message_counts.values().sum::<u64>(), n as u64);
    assert_eq!(summary.channels.len(), 2);
    assert_eq!(summary.metadata_indexes.len(), 1);
    assert!(summary.chunk_indexes.is_empty(), "no per-chunk state");
}

#[test]
fn a_flipped_byte_in_a_chunk_is_caught() {
    let mut bytes = write_log(500);
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x5a;
    let failed = mcap::MessageStream::new(&bytes)
        .map(|s| s.into_iter().any(|m| m.is_err()))
        .unwrap_or(true);
    assert!(
        failed,
        "damage is reported, not decoded into wrong messages"
    );
}
