//! Where the time goes before (and in) the first step of a field flow on a grid: the grid
//! complex, its connectivity (from the cells and from the grid), the operator's pattern, one
//! assembly of `L` and `M` (cell by cell where the grid's layers allow, and per vertex), and whole
//! flows of 0, 1 and 2 steps.
//!
//! ```sh
//! cargo run --release --example field_setup_timings -- [SIZE] [--anisotropic] [--image]
//! ```
//!
//! `SIZE` (default 128) gives a `SIZE^3` scalar volume (or a `SIZE x SIZE` RGB image with
//! `--image`) of a noisy step, deterministic. Prints one line per stage (seconds) and the
//! thread count; the setup before the first step is the 0-step flow's time.

use std::time::Instant;

use beltrami::engine::nd::operator::fill_stiffness;
use beltrami::engine::nd::{
    Complex, FlowMethod, FlowParams, GridComplex, GridConnectivity, GridParams, ImageComplex,
    NoControl, Simplicial, VertexAdjacency, VolumeComplex, stiffness_pattern,
};
use beltrami::engine::operators::ring::RingParams;

fn noisy(count: usize, channels: usize, edge: impl Fn(usize) -> bool) -> Vec<f64> {
    // A step plus deterministic pseudo-random noise (xorshift).
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    (0..count * channels)
        .map(|i| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let noise = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            (if edge(i / channels) { 1.0 } else { 0.0 }) + 0.2 * noise
        })
        .collect()
}

fn time<T>(label: &str, f: impl FnOnce() -> T) -> T {
    let t = Instant::now();
    let out = f();
    println!("{label:<28} {:8.3} s", t.elapsed().as_secs_f64());
    out
}

fn stages<const K: usize>(build: impl Fn() -> GridComplex<K>, method: FlowMethod)
where
    Complex<K>: Simplicial<K>,
    GridComplex<K>: GridConnectivity<K>,
{
    let grid = time("grid complex", &build);
    let complex = grid.complex();
    let from_cells = time("topology from the cells", || complex.topology());
    let topology = time("topology from the grid", || grid.topology());
    let mut pattern = time("stiffness pattern", || stiffness_pattern(&topology));
    let mut masses = vec![0.0; topology.vertex_count()];
    time("assemble L and M", || {
        fill_stiffness(
            &mut pattern,
            &mut masses,
            complex,
            &topology,
            &RingParams::default(),
            None,
        )
    });
    // The same assembly through the cells' topology, which knows no layers: per vertex.
    time("assemble L and M, per vertex", || {
        fill_stiffness(
            &mut pattern,
            &mut masses,
            complex,
            &from_cells,
            &RingParams::default(),
            None,
        )
    });
    drop((topology, from_cells, pattern, masses));
    for steps in [0, 1, 2] {
        let params = FlowParams {
            steps,
            ..FlowParams::for_method(method)
        };
        time(&format!("flow, {steps} steps"), || {
            grid.smooth(&params, &NoControl).expect("the flow")
        });
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let size: usize = args.iter().find_map(|a| a.parse().ok()).unwrap_or(128);
    let method = if args.iter().any(|a| a == "--anisotropic") {
        FlowMethod::Anisotropic
    } else {
        FlowMethod::Isotropic
    };
    println!(
        "threads {}, size {size}, {method:?}",
        rayon::current_num_threads()
    );
    if args.iter().any(|a| a == "--image") {
        let values = noisy(size * size, 3, |v| v % size > size / 2);
        stages(
            || ImageComplex::image(&values, [size, size], 3, &GridParams::default()).unwrap(),
            method,
        );
    } else {
        let values = noisy(size * size * size, 1, |v| v % size > size / 2);
        stages(
            || VolumeComplex::volume(&values, [size; 3], 1, &GridParams::default()).unwrap(),
            method,
        );
    }
}
