use std::time::Instant;
use swarm_agents::{Engine, Law, LeaderSpec, Motion, Scenario, SweepPath};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let n: usize = a[1].parse().unwrap();
    let law = match a[2].as_str() {
        "fni" => Law::FNI,
        "mi" => Law::MI,
        "sni" => Law::SNI,
        _ => panic!(),
    };
    let path = if a[3] == "ref" {
        SweepPath::Reference
    } else {
        SweepPath::Fast
    };
    let steps: u64 = a[4].parse().unwrap();
    let block: usize = a.get(5).map(|s| s.parse().unwrap()).unwrap_or(0);
    let l = n as u32 - 1;
    let s = Scenario {
        size: n,
        law,
        leaders: vec![LeaderSpec {
            cells: vec![(l, 0)],
            motion: Motion::uniform(
                std::env::var("SPEED")
                    .ok()
                    .map(|s| s.parse().unwrap())
                    .unwrap_or(0.05),
                [1.0, -1.0],
                None,
            )
            .unwrap(),
        }],
    };
    let t = Instant::now();
    let mut e = Engine::with_path(&s, path).unwrap();
    if block > 0 {
        e.set_block_steps(block);
    }
    eprintln!("build {:?} block {}", t.elapsed(), e.block_steps());
    let w: u64 = std::env::var("WARM")
        .ok()
        .map(|s| s.parse().unwrap())
        .unwrap_or(3);
    e.advance_many(w);
    let t = Instant::now();
    e.advance_many(steps);
    let dt = t.elapsed().as_secs_f64();
    println!(
        "{n} {} {:?} {:.3} ns/cell",
        a[2],
        path,
        dt * 1e9 / (steps as f64 * (n * n) as f64)
    );
}
