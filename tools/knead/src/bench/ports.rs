//! Type-erased senders and receivers of every block kind, over the knead bus wrapper, over
//! bare iceoryx2 ports (to measure what the wrapper adds) and over a Unix-domain socket (the
//! baseline). Every variant carries the same bytes and stamps them at the same point: just
//! before handing the sample over.

use std::any::Any;
use std::io::{Read, Write};
use std::os::unix::net::UnixStream;

use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use knead_blocks::{Block, BlockKind, boxed_zeroed, with_block};
use knead_bus::clock::monotonic_ns;
use knead_bus::{BusNode, Publisher, Subscriber, WaitLoop, Wakeable};

use super::latency::Latency;
use super::load::fill;

/// Sends one sample of its kind.
pub trait KindSender {
    fn send(&mut self) -> Result<(), String>;
}

/// Drains its kind's samples into a latency histogram.
pub trait KindReceiver {
    fn drain(&self, lat: &mut Latency) -> Result<usize, String>;
    fn wakeable(&self) -> Option<&dyn Wakeable> {
        None
    }
}

struct Wrapped<B: Block>(Publisher<B>);

impl<B: Block + Any> KindSender for Wrapped<B> {
    fn send(&mut self) -> Result<(), String> {
        self.0
            .publish(|b| fill(b))
            .map(|_| ())
            .map_err(|e| e.to_string())
    }
}

struct WrappedSub<B: Block>(Subscriber<B>);

impl<B: Block> KindReceiver for WrappedSub<B> {
    fn drain(&self, lat: &mut Latency) -> Result<usize, String> {
        let mut n = 0;
        while let Some(s) = self.0.receive().map_err(|e| e.to_string())? {
            lat.record(s.recv_ns as i64 - s.header().stamp_ns as i64);
            n += 1;
        }
        Ok(n)
    }
    fn wakeable(&self) -> Option<&dyn Wakeable> {
        Some(&self.0)
    }
}

/// Wrapper publishers of every kind (in `BlockKind::ALL` order).
pub fn wrapped_senders(node: &BusNode, notify: bool) -> Result<Vec<Box<dyn KindSender>>, String> {
    let mut out: Vec<Box<dyn KindSender>> = Vec::new();
    for kind in BlockKind::ALL {
        with_block!(kind, B => {
            let p = node.publisher::<B>().on_service(kind.service()).notify(notify).create().map_err(|e| e.to_string())?;
            out.push(Box::new(Wrapped(p)));
        });
    }
    Ok(out)
}

/// Wrapper subscribers of every kind, each buffering every sample.
pub fn wrapped_receivers(node: &BusNode) -> Result<Vec<Box<dyn KindReceiver>>, String> {
    let mut out: Vec<Box<dyn KindReceiver>> = Vec::new();
    for kind in BlockKind::ALL {
        with_block!(kind, B => {
            let s = node.subscriber::<B>().on_service(kind.service()).every_sample().create().map_err(|e| e.to_string())?;
            out.push(Box::new(WrappedSub(s)));
        });
    }
    Ok(out)
}

/// Attaches every receiver that can wake a WaitSet.
pub fn attach_all<'a>(wait: &mut WaitLoop<'a>, receivers: &'a [Box<dyn KindReceiver>]) {
    for r in receivers {
        if let Some(w) = r.wakeable() {
            wait.attach(w);
        }
    }
}

fn bare_service<B: Block>(
    node: &Node<ipc::Service>,
    service: &str,
) -> Result<PortFactory<ipc::Service, B, ()>, String> {
    let name = format!("knead-bench-bare/{service}");
    let name = ServiceName::new(&name).map_err(|e| format!("{e:?}"))?;
    knead_bus::with_qos(node.service_builder(&name).publish_subscribe::<B>())
        .open_or_create()
        .map_err(|e| format!("{e:?}"))
}

struct Bare<B: Block> {
    port: iceoryx2::port::publisher::Publisher<ipc::Service, B, ()>,
    seq: u64,
    _service: PortFactory<ipc::Service, B, ()>,
}

impl<B: Block + Any> KindSender for Bare<B> {
    fn send(&mut self) -> Result<(), String> {
        let mut uninit = self.port.loan_uninit().map_err(|e| format!("{e:?}"))?;
        // SAFETY: the loaned block is exclusively ours; all-zero is a valid block.
        let mut sample = unsafe {
            core::ptr::write_bytes(uninit.payload_mut().as_mut_ptr(), 0, 1);
            uninit.assume_init()
        };
        let b = sample.payload_mut();
        fill(b);
        self.seq += 1;
        b.header_mut().seq = self.seq;
        b.header_mut().stamp_ns = monotonic_ns();
        sample.send().map(|_| ()).map_err(|e| format!("{e:?}"))
    }
}

struct BareSub<B: Block> {
    port: iceoryx2::port::subscriber::Subscriber<ipc::Service, B, ()>,
    _service: PortFactory<ipc::Service, B, ()>,
}

impl<B: Block> KindReceiver for BareSub<B> {
    fn drain(&self, lat: &mut Latency) -> Result<usize, String> {
        let mut n = 0;
        while let Some(s) = self.port.receive().map_err(|e| format!("{e:?}"))? {
            let now = monotonic_ns();
            lat.record(now as i64 - s.payload().header().stamp_ns as i64);
            n += 1;
        }
        Ok(n)
    }
}

/// Bare iceoryx2 publishers on `knead-bench-bare/<service>`.
pub fn bare_senders(node: &Node<ipc::Service>) -> Result<Vec<Box<dyn KindSender>>, String> {
    let mut out: Vec<Box<dyn KindSender>> = Vec::new();
    for kind in BlockKind::ALL {
        with_block!(kind, B => {
            let service = bare_service::<B>(node, kind.service())?;
            let port = service.publisher_builder().create().map_err(|e| format!("{e:?}"))?;
            out.push(Box::new(Bare { port, seq: 0, _service: service }));
        });
    }
    Ok(out)
}

/// Bare iceoryx2 subscribers on `knead-bench-bare/<service>`.
pub fn bare_receivers(node: &Node<ipc::Service>) -> Result<Vec<Box<dyn KindReceiver>>, String> {
    let mut out: Vec<Box<dyn KindReceiver>> = Vec::new();
    for kind in BlockKind::ALL {
        with_block!(kind, B => {
            let service = bare_service::<B>(node, kind.service())?;
            let port = service
                .subscriber_builder()
                .buffer_size(B::QOS.buffer)
                .create()
                .map_err(|e| format!("{e:?}"))?;
            out.push(Box::new(BareSub { port, _service: service }));
        });
    }
    Ok(out)
}

/// A heap block that can be rebuilt in place the way a publisher builds a loaned sample.
trait Rebuild {
    fn rebuild(&mut self) -> &mut [u8];
}

impl<B: Block + Any> Rebuild for Box<B> {
    fn rebuild(&mut self) -> &mut [u8] {
        let block: &mut B = self.as_mut();
        // SAFETY: all-zero is a valid block; the slice covers exactly this block, which has
        // no padding.
        unsafe {
            core::ptr::write_bytes(block as *mut B, 0, 1);
            fill(&mut *(block as *mut B));
            core::slice::from_raw_parts_mut(block as *mut B as *mut u8, size_of::<B>())
        }
    }
}

/// Sends blocks over a Unix stream socket: `[u32 kind][u32 len][bytes]`.
pub struct UdsSender {
    stream: UnixStream,
    blocks: Vec<Box<dyn Rebuild>>,
    seq: u64,
}

impl UdsSender {
    /// Allocates one block per kind.
    pub fn new(stream: UnixStream) -> Self {
        let blocks = BlockKind::ALL
            .into_iter()
            .map(|kind| with_block!(kind, B => Box::new(boxed_zeroed::<B>()) as Box<dyn Rebuild>))
            .collect();
        UdsSender {
            stream,
            blocks,
            seq: 0,
        }
    }

    /// Rebuilds, stamps and writes one block of `kind`.
    pub fn send(&mut self, kind: BlockKind) -> Result<(), String> {
        let bytes = self.blocks[kind as usize].rebuild();
        self.seq += 1;
        bytes[0..8].copy_from_slice(&self.seq.to_le_bytes());
        bytes[8..16].copy_from_slice(&monotonic_ns().to_le_bytes());
        let mut head = [0u8; 8];
        head[0..4].copy_from_slice(&(kind as u32).to_le_bytes());
        head[4..8].copy_from_slice(&(bytes.len() as u32).to_le_bytes());
        self.stream.write_all(&head).map_err(|e| e.to_string())?;
        self.stream.write_all(bytes).map_err(|e| e.to_string())
    }
}

/// Reads blocks from a Unix stream socket until EOF, recording latency per kind.
pub fn uds_receive(mut stream: UnixStream, lat: &mut [Latency]) -> Result<(), String> {
    let max = BlockKind::ALL.iter().map(|k| k.size()).max().unwrap_or(0);
    let mut buf = vec![0u8; max];
    let mut head = [0u8; 8];
    loop {
        match stream.read_exact(&mut head) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(()),
            Err(e) => return Err(e.to_string()),
        }
        let kind = u32::from_le_bytes(head[0..4].try_into().expect("4")) as usize;
        let len = u32::from_le_bytes(head[4..8].try_into().expect("4")) as usize;
        if kind >= lat.len() || len > max {
            return Err(format!("bad frame: kind {kind}, {len} bytes"));
        }
        stream
            .read_exact(&mut buf[..len])
            .map_err(|e| e.to_string())?;
        let now = monotonic_ns();
        let stamp = u64::from_le_bytes(buf[8..16].try_into().expect("8"));
        lat[kind].record(now as i64 - stamp as i64);
    }
}
