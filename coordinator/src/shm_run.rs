//! Driving agent processes over shared memory.

use crate::scene::RunConfig;
use anyhow::{Context, Result};
use std::path::PathBuf;
use std::time::Duration;
use swarm_agents::band::Assembler;
use swarm_agents::shm::{ShmCoordinator, ShmOptions, unique_prefix, write_scenario_file};
use swarm_agents::transport::{DriveError, DriveOptions, StepSink, StepSource, drive};

/// The `swarm-agent` executable: next to this one (or one level up, for test binaries).
pub fn agent_exe() -> Result<PathBuf> {
    sibling_exe("swarm-agent")
}

/// A workspace executable next to this one (or one level up, for test binaries).
pub fn sibling_exe(name: &str) -> Result<PathBuf> {
    let me = std::env::current_exe().context("locating this executable")?;
    let dir = me.parent().context("locating this executable's folder")?;
    for candidate in [dir.join(name), dir.join("..").join(name)] {
        if candidate.is_file() {
            return Ok(candidate);
        }
    }
    anyhow::bail!(
        "{name} was not found next to {} (build the workspace: cargo build --release)",
        me.display()
    )
}

/// Spawns `agents` agent processes for `config`, drives them, and shuts them down (no process is
/// left behind, whatever happens).
pub fn drive_shm(
    config: &RunConfig,
    agents: usize,
    opts: DriveOptions,
    assembler: &mut Assembler,
    source: &mut StepSource<'_>,
    sink: &mut StepSink<'_>,
    stop: &dyn Fn() -> bool,
) -> Result<Result<u64, DriveError>> {
    let prefix = unique_prefix("run");
    let scenario_file =
        std::env::temp_dir().join(format!("swarm-{}.scenario", prefix.replace('/', "-")));
    write_scenario_file(&scenario_file, &config.scenario)
        .with_context(|| format!("writing {}", scenario_file.display()))?;
    let spawned = ShmCoordinator::spawn(&ShmOptions {
        agent_exe: agent_exe()?,
        scene_path: scenario_file.clone(),
        agents,
        window: opts.window as usize,
        collect: opts.collect,
        prefix,
        steps_override: None,
        halo_delay: config.approx.halo_delay,
    });
    let mut link = match spawned {
        Ok(link) => link,
        Err(e) => {
            let _ = std::fs::remove_file(&scenario_file);
            return Err(anyhow::Error::new(e).context("starting the agents"));
        }
    };
    let result = drive(&mut link, opts, Some(assembler), source, sink, stop);
    let _ = link.shutdown(Duration::from_secs(2));
    let _ = std::fs::remove_file(&scenario_file);
    Ok(result)
}
