//! Time per smoothing step, direct against iterative solves, and the step's linear system for
//! an external solver.
//!
//! `cargo run --release --example smooth_step_timings -- LEVEL OUT_DIR [--runs N]
//! [--no-direct-steps]` smooths a noisy octahedron sphere of `4^LEVEL * 4 + 2` vertices (8:
//! 262,146; 9: 1,048,578) and prints JSON with the best of N (3) times of:
//!
//! - `symbolic_s`, `factor_solve_s`: the Cholesky analysis (once per topology) and the numeric
//!   Cholesky + solve of one implicit step's system; `cg_solve_s`: the same system solved by
//!   conjugate gradients as the flow does (for the displacement, from zero);
//! - `full_step_s`: one full implicit step with the default solver choice (`MeshSolver::Auto`:
//!   L and M refilled, system assembled, solved, volume kept), and the same step with each
//!   solver forced (`full_step_direct_s`, `full_step_iterative_s`, with `cg_iterations`);
//! - `anisotropic_step_direct_s`, `anisotropic_step_iterative_s`: one anisotropic step (the
//!   classification's mollification included), LU against BiCGSTAB, with
//!   `anisotropic_iterations` (the most of its solves);
//! - `implicit_apart_h`, `anisotropic_apart_h`: the largest distance between the direct and the
//!   iterative step's vertices, in units of the mean edge length.
//!
//! `--no-direct-steps` leaves out the direct full steps (tens of seconds each at level 9).
//! It writes the implicit system `A = M + dt L` (CSR: `indptr` u64, `indices` u32, `data` f64)
//! and its right-hand side `M x` (`#V x 3` f64, row-major) as raw little-endian files into
//! OUT_DIR, for benches/smooth_speed.py to solve with SciPy.

use std::time::Instant;

use beltrami::engine::linalg::SymmetricSolver;
use beltrami::engine::linalg::cg::{CgParams, conjugate_gradient};
use beltrami::engine::mesh::Topology;
use beltrami::engine::shapes::{octahedron_sphere, with_normal_noise};
use beltrami::engine::smoothing::{
    MeshSolver, SmoothMethod, SmoothParams, Smoothed, implicit_system, smooth_surface,
};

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
    let runs: usize = args
        .iter()
        .position(|a| a == "--runs")
        .and_then(|i| args.get(i + 1)?.parse().ok())
        .unwrap_or(3);
    let direct_steps = !args.iter().any(|a| a == "--no-direct-steps");
    let params = SmoothParams {
        steps: 1,
        ..Default::default()
    };
    let step = |method, solver| {
        let params = SmoothParams {
            method,
            solver,
            ..params
        };
        best(runs, || {
            smooth_surface(&mesh, &topology, &params, &()).unwrap()
        })
    };
    let iterative = MeshSolver::Iterative(CgParams::default());
    let (t_step, _) = step(SmoothMethod::Implicit, MeshSolver::Auto);
    let (t_iterative, implicit_iterative) = step(SmoothMethod::Implicit, iterative);
    let (t_aniso_iterative, aniso_iterative) = step(SmoothMethod::Anisotropic, iterative);
    let apart = |a: &Smoothed, b: &Smoothed| {
        a.positions
            .iter()
            .zip(&b.positions)
            .map(|(p, q)| (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>().sqrt())
            .fold(0.0, f64::max)
            / h
    };
    let direct = direct_steps.then(|| {
        let (t_direct, implicit_direct) = step(SmoothMethod::Implicit, MeshSolver::Direct);
        let (t_aniso_direct, aniso_direct) = step(SmoothMethod::Anisotropic, MeshSolver::Direct);
        format!(
            ",\"full_step_direct_s\":{t_direct},\"anisotropic_step_direct_s\":{t_aniso_direct},\"implicit_apart_h\":{},\"anisotropic_apart_h\":{}",
            apart(&implicit_direct, &implicit_iterative),
            apart(&aniso_direct, &aniso_iterative)
        )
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
    let (t_symbolic, solver) = best(runs, || SymmetricSolver::new(&a).unwrap());
    let (t_solve, x) = best(runs, || {
        let mut x = rhs.clone();
        solver.factor(&a.values).unwrap().solve(&mut x).unwrap();
        x
    });
    // As the flow solves it: the displacement d = x' - x from d = 0, A d = b - A x.
    let (t_cg, _) = best(runs, || {
        let ax = a.multiply(mesh.positions());
        let residual: Vec<f64> = rhs
            .iter()
            .zip(&ax)
            .flat_map(|(b, ax)| (0..3).map(move |k| b[k] - ax[k]))
            .collect();
        let mut d = vec![0.0; residual.len()];
        conjugate_gradient(&a, &residual, &mut d, 3, &CgParams::default()).unwrap()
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
        "{{\"vertices\":{},\"nonzeros\":{},\"threads\":{},\"runs\":{runs},\"symbolic_s\":{t_symbolic},\"factor_solve_s\":{t_solve},\"cg_solve_s\":{t_cg},\"full_step_s\":{t_step},\"full_step_iterative_s\":{t_iterative},\"cg_iterations\":{},\"anisotropic_step_iterative_s\":{t_aniso_iterative},\"anisotropic_iterations\":{},\"max_residual\":{residual}{}}}",
        mesh.vertex_count(),
        a.values.len(),
        rayon::current_num_threads(),
        implicit_iterative.report.solver.most_iterations,
        aniso_iterative.report.solver.most_iterations,
        direct.unwrap_or_default()
    );
}
