//! The gateway's configuration file: which host this is, where its peer is, and which block
//! services cross the link in each direction.
//!
//! ```toml
//! [gateway]
//! host = "rt"                       # this host: its services go out on knead/rt/<service>
//! peer = "workstation"              # the other host: its services come in from knead/workstation/<service>
//! listen = ["tcp/10.77.0.1:7447"]   # zenoh endpoints this gateway listens on
//! connect = []                      # zenoh endpoints of the peer's gateway
//! export = ["robot/state", "camera/points"]
//! import = ["estimate/deformable", "plan"]
//! clock_probe_period = 0.1          # s between clock-offset probes (default 0.1)
//! link_timeout = 0.3                # s without a probe reply before the link is reported lost
//! ```

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use knead_blocks::BlockKind;
use serde::Deserialize;

/// `[gateway]` as written in the file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct GatewaySection {
    host: String,
    peer: String,
    #[serde(default)]
    listen: Vec<String>,
    #[serde(default)]
    connect: Vec<String>,
    #[serde(default)]
    export: Vec<String>,
    #[serde(default)]
    import: Vec<String>,
    #[serde(default = "default_probe_period")]
    clock_probe_period: f64,
    #[serde(default = "default_link_timeout")]
    link_timeout: f64,
}

fn default_probe_period() -> f64 {
    0.1
}

fn default_link_timeout() -> f64 {
    0.3
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GatewayFile {
    gateway: GatewaySection,
}

/// A validated gateway configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct GatewayConfig {
    /// This host's name (a zenoh key segment).
    pub host: String,
    /// The peer host's name.
    pub peer: String,
    /// Endpoints to listen on, as zenoh locators (`tcp/IP:PORT`).
    pub listen: Vec<String>,
    /// Endpoints to connect to.
    pub connect: Vec<String>,
    /// Local services sent to the peer.
    pub export: Vec<BlockKind>,
    /// The peer's services published here.
    pub import: Vec<BlockKind>,
    /// Seconds between clock probes.
    pub clock_probe_period: f64,
    /// Seconds without a probe reply before the link counts as lost.
    pub link_timeout: f64,
}

/// A gateway configuration that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// Syntax, an unknown key or a wrong type.
    #[error("{path}:{line}: {message}")]
    Syntax {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// The parser's message.
        message: String,
    },
    /// A value that parses but is not usable.
    #[error("{path}: {field}: {message}")]
    Field {
        /// The file.
        path: PathBuf,
        /// Dotted field, e.g. `gateway.connect[0]`.
        field: String,
        /// What was expected and what was found.
        message: String,
    },
}

/// Reads and validates a gateway configuration file.
pub fn load(path: &Path) -> Result<GatewayConfig, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&text, path)
}

/// Parses and validates configuration text (`path` names it in errors).
pub fn parse(text: &str, path: &Path) -> Result<GatewayConfig, ConfigError> {
    let file: GatewayFile = toml::from_str(text).map_err(|e| ConfigError::Syntax {
        path: path.to_path_buf(),
        line: e
            .span()
            .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1)
            .unwrap_or(1),
        message: e.message().to_string(),
    })?;
    let g = file.gateway;
    let field = |field: String, message: String| ConfigError::Field {
        path: path.to_path_buf(),
        field,
        message,
    };
    for (name, value) in [("gateway.host", &g.host), ("gateway.peer", &g.peer)] {
        if !is_key_segment(value) {
            return Err(field(
                name.into(),
                format!("expected a name of letters, digits, '-' and '_', found {value:?}"),
            ));
        }
    }
    if g.host == g.peer {
        return Err(field(
            "gateway.peer".into(),
            format!(
                "expected another host than gateway.host, found {:?}",
                g.peer
            ),
        ));
    }
    for (name, list) in [
        ("gateway.listen", &g.listen),
        ("gateway.connect", &g.connect),
    ] {
        for (i, endpoint) in list.iter().enumerate() {
            if let Err(message) = check_endpoint(endpoint) {
                return Err(field(format!("{name}[{i}]"), message));
            }
        }
    }
    if g.listen.is_empty() && g.connect.is_empty() {
        return Err(field(
            "gateway.listen".into(),
            "expected at least one endpoint in gateway.listen or gateway.connect, found none"
                .into(),
        ));
    }
    let export = services("gateway.export", &g.export).map_err(|(f, m)| field(f, m))?;
    let import = services("gateway.import", &g.import).map_err(|(f, m)| field(f, m))?;
    if export.is_empty() && import.is_empty() {
        return Err(field(
            "gateway.export".into(),
            "expected at least one service in gateway.export or gateway.import, found none".into(),
        ));
    }
    if let Some((i, kind)) = import.iter().enumerate().find(|(_, k)| export.contains(k)) {
        return Err(field(
            format!("gateway.import[{i}]"),
            format!(
                "{:?} is also exported: a service has one producing host",
                kind.service()
            ),
        ));
    }
    for (name, v, max) in [
        ("gateway.clock_probe_period", g.clock_probe_period, 10.0),
        ("gateway.link_timeout", g.link_timeout, 60.0),
    ] {
        if !(v.is_finite() && v > 0.0 && v <= max) {
            return Err(field(
                name.into(),
                format!("expected seconds in (0, {max}], found {v}"),
            ));
        }
    }
    if g.link_timeout < g.clock_probe_period {
        return Err(field(
            "gateway.link_timeout".into(),
            format!(
                "expected at least gateway.clock_probe_period ({} s), found {} s",
                g.clock_probe_period, g.link_timeout
            ),
        ));
    }
    Ok(GatewayConfig {
        host: g.host,
        peer: g.peer,
        listen: g.listen,
        connect: g.connect,
        export,
        import,
        clock_probe_period: g.clock_probe_period,
        link_timeout: g.link_timeout,
    })
}

fn is_key_segment(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 64
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

/// `tcp/IP:PORT` (IPv4 or `[IPv6]`), the only transport this gateway is built with.
fn check_endpoint(endpoint: &str) -> Result<(), String> {
    let expected = "expected a zenoh endpoint tcp/IP:PORT (e.g. \"tcp/10.77.0.1:7447\")";
    let Some(addr) = endpoint.strip_prefix("tcp/") else {
        return Err(format!("{expected}, found {endpoint:?}"));
    };
    match addr.parse::<SocketAddr>() {
        Ok(a) if a.port() != 0 => Ok(()),
        Ok(_) => Err(format!("{expected}, found port 0 in {endpoint:?}")),
        Err(_) => Err(format!("{expected}, found {endpoint:?}")),
    }
}

fn services(name: &str, list: &[String]) -> Result<Vec<BlockKind>, (String, String)> {
    let mut out = Vec::new();
    for (i, s) in list.iter().enumerate() {
        let Some(kind) = BlockKind::ALL.into_iter().find(|k| k.service() == s) else {
            let known: Vec<&str> = BlockKind::ALL.iter().map(|k| k.service()).collect();
            return Err((
                format!("{name}[{i}]"),
                format!(
                    "unknown service {s:?}; expected one of {}",
                    known.join(", ")
                ),
            ));
        };
        if out.contains(&kind) {
            return Err((
                format!("{name}[{i}]"),
                format!("service {s:?} is listed twice"),
            ));
        }
        out.push(kind);
    }
    Ok(out)
}
