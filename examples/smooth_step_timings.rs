//! Time per implicit smoothing step, and the step's linear system for an external solver.
//!
//! `cargo run --release --example smooth_step_timings -- LEVEL OUT_DIR` smooths a noisy
//! octahedron sphere of `4^LEVEL * 4 + 2` vertices (8: 262,146; 9: 1,048,578) and prints JSON
//! with the best of 3 times of: the symbolic analysis (once per topology), one full implicit
//! step (L and M refilled, system assembled, Cholesky, solve, volume kept), and the linear
//! algebra alone (numeric Cholesky + solve of the same system). It writes that system
//! `A = M + dt L` (CSR: `indptr` u64, `indices` u32, `data` f64) and its right-hand side `M x`
//! (`#V x 3` f64, row-major) as raw little-endian files into OUT_DIR, for
//! benches/smooth_speed.py to solve with SciPy.

use std::time::Instant;

use beltrami::engine::linalg::SymmetricSolver;
use beltrami::engine::mesh::Topology;
use beltrami::engine::shapes::{octahedron_sphere, with_normal_noise};
use beltrami::engine::smoothing::{SmoothParams, implicit_system, smooth_surface};

fn best<T>(runs: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..runs {
        let t = Instant::now();
        let r = f();
        best = best.min(t.elapsed().as_secs_f64());
        out = Some(r);
    }
    (best, out.unwrap())
}

fn write(path: &std::path::Path, bytes: impl Iterator<Item = u8>) {
    std::fs::write(path, bytes.collect::<Vec<u8>>()).unwrap();
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let level: u32 = args.first().and_then(|a| a.parse().ok()).unwrap_or(8);
    let out_dir = std::path::PathBuf::from(args.get(1).map_or("bench-out", String::as_str));
    std::fs::create_dir_all(&out_dir).unwrap();
    let clean = octahedron_sphere(level);
    let h = clean.mean_edge_length();
    let mesh = with_normal_noise(&clean, 0.3 * h, 1);
    let topology = Topology::new(&mesh);
    let params = SmoothParams {
        steps: 1,
        ..Default::default()
    };
    let (t_step, _) = best(3, || {
        smooth_surface(&mesh, &topology, &params, &()).unwrap()
    });
    // The same system as the step's: A = M + dt L, b = M x (a closed mesh: nothing fixed).
    let (mut a, areas) = implicit_system(&mesh, &topology, &params.ring);
    let dt = params.time_step * h * h;
    for (i, &area) in areas.iter().enumerate() {
        for k in a.row_offsets[i]..a.row_offsets[i + 1] {
            a.values[k] *= dt;
            if a.columns[k] as usize == i {
                a.values[k] += area;
            }
        }
    }
    let rhs: Vec<[f64; 3]> = mesh
        .positions()
        .iter()
        .zip(&areas)
        .map(|(x, m)| x.map(|c| c * m))
        .collect();
    let (t_symbolic, solver) = best(3, || SymmetricSolver::new(&a).unwrap());
    let (t_solve, x) = best(3, || {
        let mut x = rhs.clone();
        solver.factor(&a.values).unwrap().solve(&mut x).unwrap();
        x
    });
    let residual = a
        .multiply(&x)
        .iter()
        .zip(&rhs)
        .flat_map(|(ax, b)| (0..3).map(move |k| (ax[k] - b[k]).abs()))
        .fold(0.0, f64::max);
    write(
        &out_dir.join("system_indptr.u64"),
        a.row_offsets.iter().flat_map(|&o| (o as u64).to_le_bytes()),
    );
    write(
        &out_dir.join("system_indices.u32"),
        a.columns.iter().flat_map(|c| c.to_le_bytes()),
    );
    write(
        &out_dir.join("system_data.f64"),
        a.values.iter().flat_map(|v| v.to_le_bytes()),
    );
    write(
        &out_dir.join("system_rhs.f64"),
        rhs.iter().flatten().flat_map(|v| v.to_le_bytes()),
    );
    println!(
        "{{\"vertices\":{},\"nonzeros\":{},\"threads\":{},\"symbolic_s\":{t_symbolic},\"factor_solve_s\":{t_solve},\"full_step_s\":{t_step},\"max_residual\":{residual}}}",
        mesh.vertex_count(),
        a.values.len(),
        rayon::current_num_threads()
    );
}
