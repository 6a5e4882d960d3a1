fn main() {
    for cells in [64usize, 256, 1024, 4096] {
        for apart in [1usize, 1] {
            let ns = swarm_agents::fast::microbench_kernel(
                cells,
                apart,
                200_000_000 / cells / 24,
                swarm_agents::Isa::Avx512,
            );
            let nsp = swarm_agents::fast::microbench_kernel(
                cells,
                apart,
                200_000_000 / cells / 24,
                swarm_agents::Isa::Portable,
            );
            println!("cells {cells} apart {apart}: avx512 {ns:.3} ns/cell  portable {nsp:.3}");
        }
    }
}
