//! The `swarm` command line.

use crate::run::TransportKind;
use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

/// Emulates a swarm of robots on a square lattice: runs scenes in agent processes over shared
/// memory, records every configuration to MCAP, and reads the logs back.
#[derive(Debug, Parser)]
#[command(name = "swarm", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Chunk compression of a log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CompressionArg {
    /// No compression.
    None,
    /// LZ4.
    Lz4,
    /// Zstandard.
    Zstd,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a scene and record every configuration C(0)..C(steps) to an MCAP log.
    Run {
        /// The scene file (TOML).
        scene: PathBuf,
        /// Where to write the log [default: ./<scene stem>.mcap].
        #[arg(long, short)]
        out: Option<PathBuf>,
        /// Run this many steps instead of the scene's `steps`.
        #[arg(long)]
        steps: Option<u64>,
        /// Do not record (measure the emulation alone).
        #[arg(long)]
        no_record: bool,
        /// Agents: a number, or `auto` to fit the scene and the cores.
        #[arg(long, default_value = "auto")]
        agents: String,
        /// How agents talk: `auto` is the in-process engine for one agent, shared memory for more.
        #[arg(long, value_enum, default_value_t = TransportKind::Auto)]
        transport: TransportKind,
        /// Steps the coordinator may command ahead of the last completed one.
        #[arg(long, default_value_t = 2)]
        window: u64,
        /// Chunk compression of the log.
        #[arg(long, value_enum, default_value_t = CompressionArg::Zstd)]
        compression: CompressionArg,
    },
    /// Print one recorded configuration as CSV (`i,j,x,y`, rows by j then i) on stdout.
    Export {
        /// The log.
        log: PathBuf,
        /// The step: a number or `last`.
        #[arg(long, default_value = "last")]
        step: String,
        /// Add the fictitious cells (the log must have recorded them).
        #[arg(long)]
        ghosts: bool,
    },
    /// Describe a log: scene, steps, channels and sizes.
    Info {
        /// The log.
        log: PathBuf,
    },
    /// Re-simulate the log's embedded scene and compare every step bit for bit.
    Verify {
        /// The log.
        log: PathBuf,
    },
    /// Draw recorded configurations like the paper's figures, one panel per step.
    Render {
        /// The log.
        log: PathBuf,
        /// Steps to draw, comma separated (`last` allowed), e.g. `1,500,1000`.
        #[arg(long, default_value = "last")]
        steps: String,
        /// Output picture, `.png` or `.svg`.
        #[arg(long, short)]
        out: PathBuf,
        /// Draw axes with ticks (lattice units).
        #[arg(long)]
        axes: bool,
        /// Pixels per panel side.
        #[arg(long, default_value_t = 420)]
        panel: u32,
    },
}
