//! `knead-gateway --config FILE [--stats-json FILE] [--check]`: forwards the configured block
//! services to and from the peer host over zenoh until SIGINT/SIGTERM.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;

/// Forwards knead block services between two hosts over zenoh.
#[derive(Parser, Debug)]
#[command(name = "knead-gateway", version)]
struct Args {
    /// The gateway configuration (TOML, `[gateway]` table).
    #[arg(long)]
    config: PathBuf,
    /// Write the counts, the clock offset and the hop latency here at exit.
    #[arg(long)]
    stats_json: Option<PathBuf>,
    /// Validate the configuration and exit.
    #[arg(long)]
    check: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let config = match knead_gateway::config::load(&args.config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("knead-gateway: {e}");
            return ExitCode::from(2);
        }
    };
    if args.check {
        println!("{}: ok", args.config.display());
        return ExitCode::SUCCESS;
    }
    match knead_gateway::run(&config, args.stats_json.as_deref()) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("knead-gateway: {e}");
            ExitCode::FAILURE
        }
    }
}
