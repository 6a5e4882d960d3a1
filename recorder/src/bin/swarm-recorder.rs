//! `swarm-recorder`: the recorder process a coordinator starts (see `swarm_recorder::process`).

use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use swarm_recorder::Compression;
use swarm_recorder::process::{RecorderArgs, run_recorder};

/// Writes a run's log from the messages its coordinator sends over shared memory.
#[derive(Debug, Parser)]
#[command(name = "swarm-recorder", version)]
struct Args {
    /// The run's service prefix.
    #[arg(long)]
    prefix: String,
    /// The log to write.
    #[arg(long)]
    out: PathBuf,
    /// The log header (JSON) written by the coordinator.
    #[arg(long)]
    header: PathBuf,
    /// Chunk compression: none, lz4 or zstd.
    #[arg(long, default_value = "zstd")]
    compression: String,
    /// Compression level (0 = the library default).
    #[arg(long, default_value_t = 0)]
    compression_level: u32,
    /// Zstandard worker threads (0: compress on the recorder's own thread).
    #[arg(long, default_value_t = 0)]
    compression_threads: u32,
    /// Virtual configurations per step, at most.
    #[arg(long, default_value_t = 0)]
    virtual_per_step: usize,
}

fn main() -> ExitCode {
    let a = Args::parse();
    let compression = match a.compression.as_str() {
        "none" => Compression::None,
        "lz4" => Compression::Lz4,
        "zstd" => Compression::Zstd,
        other => {
            eprintln!("swarm-recorder: error: --compression takes none, lz4 or zstd, not {other}");
            return ExitCode::from(2);
        }
    };
    // Stop requests go to the coordinator, which finishes the log through us.
    let ignore = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        let _ = signal_hook::flag::register(sig, std::sync::Arc::clone(&ignore));
    }
    let args = RecorderArgs {
        prefix: a.prefix,
        out: a.out,
        header_file: a.header,
        compression,
        compression_level: a.compression_level,
        compression_threads: a.compression_threads,
        virtual_per_step: a.virtual_per_step,
    };
    match run_recorder(&args) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("swarm-recorder: error: {e}");
            ExitCode::from(1)
        }
    }
}
