//! Driving agent processes over shared memory (pending).
use crate::scene::RunConfig;
use anyhow::Result;
use swarm_agents::band::Assembler;
use swarm_agents::transport::{DriveError, DriveOptions, StepSink, StepSource};
#[allow(unused)]
pub fn drive_shm(
    config: &RunConfig,
    agents: usize,
    opts: DriveOptions,
    assembler: &mut Assembler,
    source: &mut StepSource<'_>,
    sink: &mut StepSink<'_>,
    stop: &dyn Fn() -> bool,
) -> Result<Result<u64, DriveError>> {
    anyhow::bail!("shared memory transport pending")
}
