//! The slow, obvious transcription of the paper's procedure that the engine is held against.
//!
//! Position form, hash-free dense arrays over the padded frame, rings found by brute force,
//! the fictitious boundary updated by the paper's own vertex and side rules (V_f1 then V_f2),
//! superposition done by running each set's history on its own. It shares no code with the
//! engine beyond the input types.

#![allow(dead_code)]

use swarm_agents::{Law, Motion, Scenario};

/// Positions of every cell of the padded frame (true and fictitious) of one history.
#[derive(Clone)]
pub struct Slow {
    pub n: i64,
    pub g: i64,
    pub pos: Vec<(f64, f64)>,
}

impl Slow {
    pub fn new(n: usize, g: usize) -> Slow {
        let (n, g) = (n as i64, g as i64);
        let w = n + 2 * g;
        let mut pos = Vec::with_capacity((w * w) as usize);
        for j in -g..n + g {
            for i in -g..n + g {
                pos.push((i as f64, j as f64));
            }
        }
        Slow { n, g, pos }
    }
    pub fn at(&self, i: i64, j: i64) -> (f64, f64) {
        let w = self.n + 2 * self.g;
        self.pos[((j + self.g) * w + i + self.g) as usize]
    }
    fn set(&mut self, i: i64, j: i64, p: (f64, f64)) {
        let w = self.n + 2 * self.g;
        self.pos[((j + self.g) * w + i + self.g) as usize] = p;
    }
    fn disp(&self, i: i64, j: i64) -> (f64, f64) {
        let p = self.at(i, j);
        (p.0 - i as f64, p.1 - j as f64)
    }
    /// Copies the displacement of (si, sj) onto (i, j).
    fn follow(&mut self, i: i64, j: i64, si: i64, sj: i64) {
        let d = self.disp(si, sj);
        self.set(i, j, (i as f64 + d.0, j as f64 + d.1));
    }

    /// One time step of the paper's procedure with `leaders` at `X + d`.
    pub fn step(&mut self, law: Law, leaders: &[(u32, u32)], d: [f64; 2]) {
        let n = self.n;
        let ring = |i: i64, j: i64| {
            leaders
                .iter()
                .map(|&(a, b)| (i - a as i64).abs().max((j - b as i64).abs()))
                .min()
                .unwrap()
        };
        // V0
        for &(a, b) in leaders {
            self.set(a as i64, b as i64, (a as f64 + d[0], b as f64 + d[1]));
        }
        let max_ring = (0..n)
            .flat_map(|j| (0..n).map(move |i| (i, j)))
            .map(|(i, j)| ring(i, j))
            .max()
            .unwrap();
        // V1 .. VR: every ring-r cell moves at once to its centroid in V(r-1).
        for r in 1..=max_ring {
            let before = self.clone();
            for j in 0..n {
                for i in 0..n {
                    if ring(i, j) != r {
                        continue;
                    }
                    let (mut s1, mut s2) = ((0.0, 0.0), (0.0, 0.0));
                    let g = before.g;
                    for dj in -g..=g {
                        for di in -g..=g {
                            let p = before.at(i + di, j + dj);
                            match di.abs().max(dj.abs()) {
                                1 => s1 = (s1.0 + p.0, s1.1 + p.1),
                                2 => s2 = (s2.0 + p.0, s2.1 + p.1),
                                _ => {}
                            }
                        }
                    }
                    let (w1, w2) = (law.first(), law.second());
                    let den = 8.0 * w1 + 16.0 * w2;
                    self.set(
                        i,
                        j,
                        ((w1 * s1.0 + w2 * s2.0) / den, (w1 * s1.1 + w2 * s2.1) / den),
                    );
                }
            }
        }
        // V_f1: the first fictitious layer, by the paper's vertex and side rules.
        let l = n - 1;
        for a in 0..n {
            self.follow(-1, a, 0, a);
            self.follow(n, a, l, a);
            self.follow(a, -1, a, 0);
            self.follow(a, n, a, l);
        }
        self.follow(-1, -1, 0, 0);
        self.follow(n, -1, l, 0);
        self.follow(-1, n, 0, l);
        self.follow(n, n, l, l);
        // V_f2: the second layer follows its first-layer neighbour.
        if self.g == 2 {
            for b in -1..=n {
                self.follow(-2, b, -1, b);
                self.follow(n + 1, b, n, b);
                self.follow(b, -2, b, -1);
                self.follow(b, n + 1, b, n);
            }
            self.follow(-2, -2, -1, -1);
            self.follow(n + 1, -2, n, -1);
            self.follow(-2, n + 1, -1, n);
            self.follow(n + 1, n + 1, n, n);
        }
    }
}

/// The slow superposed run: every set's history alone, then `X + sum of displacements`, with
/// each leader cell at `X + d_a(m)`. Returns `C(1) .. C(steps)`, interleaved x, y row-major by j.
pub fn slow_run(s: &Scenario, steps: u64) -> Vec<Vec<f64>> {
    let n = s.size as i64;
    let mut histories: Vec<Slow> = s
        .leaders
        .iter()
        .map(|_| Slow::new(s.size, s.law.depth()))
        .collect();
    let mut out = Vec::new();
    for m in 1..=steps {
        for (h, set) in histories.iter_mut().zip(&s.leaders) {
            h.step(s.law, &set.cells, set.motion.displacement(m));
        }
        let mut conf = Vec::with_capacity((2 * n * n) as usize);
        for j in 0..n {
            for i in 0..n {
                let leader = s
                    .leaders
                    .iter()
                    .find(|set| set.cells.contains(&(i as u32, j as u32)));
                let u = match leader {
                    Some(set) => {
                        let d = set.motion.displacement(m);
                        (d[0], d[1])
                    }
                    None => histories.iter().fold((0.0, 0.0), |acc, h| {
                        let d = h.disp(i, j);
                        (acc.0 + d.0, acc.1 + d.1)
                    }),
                };
                conf.push(i as f64 + u.0);
                conf.push(j as f64 + u.1);
            }
        }
        out.push(conf);
    }
    out
}

/// Largest displacement component any leader has had up to step `m`.
pub fn leader_bound(s: &Scenario, m: u64) -> f64 {
    let mut b: f64 = 0.0;
    for set in &s.leaders {
        for k in 0..=m {
            let d = set.motion.displacement(k);
            b = b.max(d[0].abs()).max(d[1].abs());
        }
    }
    b
}

pub fn uniform(speed: f64, dir: [f64; 2]) -> Motion {
    Motion::uniform(speed, dir, None).unwrap()
}
