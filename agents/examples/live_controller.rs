//! A small live controller: drives leader set 0 of a running `swarm run` whose scene has
//! `motion = { kind = "live" }`, publishing one displacement per step on the live service.
//!
//! ```sh
//! swarm run scenes/live-circle.toml --live-service swarm/live &
//! cargo run --release -p swarm-agents --example live_controller -- swarm/live 500 0.5
//! ```
//! Arguments: service name, steps, radius (lattice units). The leader goes once round a circle
//! of that radius through its reference position, one lap per 500 steps, at up to 2000 steps
//! per second.

use std::time::Duration;
use swarm_agents::live::LivePublisher;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let service = args
        .first()
        .map_or(swarm_agents::live::DEFAULT_SERVICE, String::as_str);
    let steps: u64 = args.get(1).map_or(Ok(500), |s| s.parse())?;
    let radius: f64 = args.get(2).map_or(Ok(0.5), |s| s.parse())?;
    let publisher = LivePublisher::open(service)?;
    if !publisher.wait_for_subscriber(Duration::from_secs(30))? {
        return Err(format!("no coordinator subscribed to {service} within 30 s").into());
    }
    for m in 1..=steps {
        let phase = std::f64::consts::TAU * m as f64 / 500.0;
        publisher.send(m, 0, radius * (phase.cos() - 1.0), radius * phase.sin())?;
        std::thread::sleep(Duration::from_micros(500));
    }
    eprintln!("live_controller: sent {steps} steps on {service}");
    Ok(())
}
