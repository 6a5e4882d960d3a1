use swarm_agents::{Engine, Isa, Law, LeaderSpec, Motion, Scenario, SweepPath};
fn cpu() -> u64 { std::fs::read_to_string("/proc/thread-self/schedstat").unwrap().split_whitespace().next().unwrap().parse().unwrap() }
fn main() {
    for (ln, law) in [("sni", Law::SNI), ("mi", Law::MI)] {
        for n in [256usize, 1024] {
            let l = n as u32 - 1;
            let s = Scenario { size: n, law, leaders: vec![LeaderSpec { cells: vec![(l, 0)], motion: Motion::uniform(0.01, [1.0, -1.0], None).unwrap() }] };
            let mut es: Vec<Engine> = [Isa::Avx512, Isa::Avx512Asm].iter().map(|&i| Engine::with_path(&s, SweepPath::FastWith(i)).unwrap()).collect();
            let steps = (60_000_000 / (n * n)) as u64;
            let mut t = vec![vec![]; 2];
            for _ in 0..7 { for (k, e) in es.iter_mut().enumerate() { let c = cpu(); e.advance_many(steps); t[k].push((cpu() - c) as f64 / (steps as f64 * (n * n) as f64)); } }
            for v in t.iter_mut() { v.sort_by(f64::total_cmp); }
            let p = es[0].positions(); let q = es[1].positions();
            assert!(p.iter().zip(&q).all(|(a, b)| a.to_bits() == b.to_bits()));
            println!("{ln} {n}: intrinsic {:.3} asm {:.3} ratio {:.2}", t[0][3], t[1][3], t[0][3] / t[1][3]);
        }
    }
}
