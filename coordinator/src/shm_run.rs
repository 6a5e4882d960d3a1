//! Driving agent processes over shared memory (pending).
use crate::scene::RunConfig;
use anyhow::Result;
use swarm_agents::band::Assembler;
use swarm_agents::transport::{DriveError, DriveOptions, StepReport};
#[allow(clippy::type_complexity, unused)]
pub fn drive_shm(
    config: &RunConfig,
    agents: usize,
    opts: DriveOptions,
    assembler: &mut Assembler,
    source: &mut dyn FnMut(u64) -> Result<Vec<[f64; 2]>, String>,
    sink: &mut dyn FnMut(&StepReport, Option<&Assembler>) -> Result<(), String>,
    stop: &dyn Fn() -> bool,
) -> Result<Result<u64, DriveError>> {
    anyhow::bail!("shared memory transport pending")
}
