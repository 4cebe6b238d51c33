//! A process's presence on the bus: one iceoryx2 node, the bus configuration, stale-resource
//! cleanup and termination signals.

use core::time::Duration;

use iceoryx2::config::Config;
use iceoryx2::node::NodeWaitFailure;
use iceoryx2::prelude::*;

use crate::error::NodeError;

/// Environment variable naming the iceoryx2 resource prefix. Different prefixes are fully
/// separate buses: tests use one per test so they can run in parallel.
pub const PREFIX_ENV: &str = "KNEAD_BUS_PREFIX";

/// Default resource prefix.
pub const DEFAULT_PREFIX: &str = "knead_";

/// Namespace of every knead service: `knead/<block service>`.
pub const NAMESPACE: &str = "knead";

/// The iceoryx2 configuration of this bus: the global configuration with knead's prefix
/// (`$KNEAD_BUS_PREFIX`, default `knead_`).
pub fn bus_config() -> Config {
    let prefix = std::env::var(PREFIX_ENV).unwrap_or_else(|_| DEFAULT_PREFIX.to_string());
    bus_config_with_prefix(&prefix)
}

/// The configuration of the bus with resource prefix `prefix`.
pub fn bus_config_with_prefix(prefix: &str) -> Config {
    // iceoryx2 warns on stderr when no config file exists; that is the normal case here.
    set_log_level_from_env_or(LogLevel::Error);
    let mut config = Config::global_config().clone();
    match FileName::new(prefix.as_bytes()) {
        Ok(p) => config.global.prefix = p,
        Err(_) => eprintln!("knead-bus: ignoring invalid bus prefix {prefix:?}"),
    }
    config
}

/// The full service name of a block service.
pub fn service_name(block_service: &str) -> String {
    format!("{NAMESPACE}/{block_service}")
}

/// What [`BusNode::cleanup_dead_nodes`] found.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Cleanup {
    /// Dead nodes whose stale resources were removed.
    pub removed: usize,
    /// Dead nodes that could not be cleaned (e.g. another user's).
    pub failed: usize,
    /// Nodes alive.
    pub alive: usize,
}

/// One iceoryx2 node. SIGINT and SIGTERM are caught by iceoryx2 and turn every wait into a
/// clean exit ([`BusNode::termination_requested`]).
pub struct BusNode {
    pub(crate) node: Node<ipc::Service>,
    pub(crate) config: Config,
    /// iceoryx2 reports a termination request once: latched here so every later ask sees it.
    terminated: std::sync::atomic::AtomicBool,
}

impl BusNode {
    /// Creates the node `name` (e.g. `knead-recorder`) on the bus.
    pub fn create(name: &str) -> Result<BusNode, NodeError> {
        Self::create_with_config(name, bus_config())
    }

    /// Creates the node `name` on the bus with resource prefix `prefix` (tests use one
    /// prefix each, so they run in parallel without seeing each other).
    pub fn create_on(name: &str, prefix: &str) -> Result<BusNode, NodeError> {
        Self::create_with_config(name, bus_config_with_prefix(prefix))
    }

    fn create_with_config(name: &str, config: Config) -> Result<BusNode, NodeError> {
        let node_name =
            NodeName::new(name).map_err(|_| NodeError::InvalidName(name.to_string()))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<ipc::Service>()
            .map_err(|e| NodeError::Create {
                name: name.to_string(),
                detail: format!("{e:?}"),
            })?;
        Ok(BusNode {
            node,
            config,
            terminated: std::sync::atomic::AtomicBool::new(false),
        })
    }

    /// The iceoryx2 node.
    pub fn raw(&self) -> &Node<ipc::Service> {
        &self.node
    }

    /// The bus configuration.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Removes the stale resources of every dead node on this bus (a process that was
    /// `kill -9`ed leaves its ports behind). Run at start by every knead process.
    pub fn cleanup_dead_nodes(&self) -> Cleanup {
        cleanup_dead_nodes(&self.config)
    }

    /// True once SIGINT or SIGTERM has been received.
    pub fn termination_requested(&self) -> bool {
        use std::sync::atomic::Ordering;
        if self.terminated.load(Ordering::Relaxed) {
            return true;
        }
        let now = matches!(
            self.node.wait(Duration::ZERO),
            Err(NodeWaitFailure::TerminationRequest | NodeWaitFailure::Interrupt)
        );
        if now {
            self.terminated.store(true, Ordering::Relaxed);
        }
        now
    }

    /// Sleeps for `period` unless a termination signal arrives first; false on termination.
    pub fn sleep(&self, period: Duration) -> bool {
        if self.terminated.load(std::sync::atomic::Ordering::Relaxed) {
            return false;
        }
        let ok = self.node.wait(period).is_ok();
        if !ok {
            self.terminated
                .store(true, std::sync::atomic::Ordering::Relaxed);
        }
        ok
    }
}

/// [`BusNode::cleanup_dead_nodes`] without a node of one's own (for `knead launch`).
pub fn cleanup_dead_nodes(config: &Config) -> Cleanup {
    let mut out = Cleanup::default();
    let _ = Node::<ipc::Service>::list(config, |state| {
        match state {
            NodeState::Alive(_) => out.alive += 1,
            NodeState::Dead(view) => match view.try_remove_stale_resources() {
                Ok(()) => out.removed += 1,
                Err(_) => out.failed += 1,
            },
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => out.failed += 1,
        }
        CallbackProgression::Continue
    });
    out
}

/// Names of the publish-subscribe services on this bus below [`NAMESPACE`].
pub fn list_services(config: &Config) -> Vec<String> {
    let mut out = Vec::new();
    let prefix = format!("{NAMESPACE}/");
    let _ = ipc::Service::list(config, |details| {
        if matches!(
            details.static_details.messaging_pattern(),
            iceoryx2::service::static_config::messaging_pattern::MessagingPattern::PublishSubscribe(
                _
            )
        ) {
            let name = details.static_details.name().to_string();
            if name.starts_with(&prefix) {
                out.push(name);
            }
        }
        CallbackProgression::Continue
    });
    out.sort();
    out.dedup();
    out
}

/// Removes every iceoryx2 resource of the bus with `prefix` (shared memory under /dev/shm,
/// files under the iceoryx2 root). Only for a bus nobody uses any more: tests and benchmarks
/// call it on their private prefix when they end.
pub fn remove_bus_resources(prefix: &str) {
    let config = bus_config_with_prefix(prefix);
    cleanup_dead_nodes(&config);
    let root = std::path::PathBuf::from(config.global.root_path().to_string());
    for dir in [std::path::PathBuf::from("/dev/shm"), root] {
        remove_prefixed(&dir, prefix);
    }
}

fn remove_prefixed(dir: &std::path::Path, prefix: &str) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if entry.file_name().to_string_lossy().starts_with(prefix) {
            let _ = std::fs::remove_file(&path);
        } else if entry.file_type().map(|t| t.is_dir()).unwrap_or(false) {
            remove_prefixed(&path, prefix);
        }
    }
}
