//! The flows: noise reduction, edge preservation, fixed points, determinism, solvers,
//! progress, cancellation and failures.

use super::limits;
use crate::engine::linalg::cg::CgParams;
use crate::engine::nd::*;
use crate::engine::shapes::{SplitMix64, octahedron_sphere};

/// A noisy image `f(x, y) + uniform noise of amplitude `noise``, row-major `H x W x 1`.
fn noisy_image(
    h: usize,
    w: usize,
    noise: f64,
    seed: u64,
    f: impl Fn(usize, usize) -> f64,
) -> (Vec<f64>, Vec<f64>) {
    let mut rng = SplitMix64::new(seed);
    let clean: Vec<f64> = (0..h * w).map(|i| f(i % w, i / w)).collect();
    let noisy = clean.iter().map(|v| v + rng.symmetric(noise)).collect();
    (clean, noisy)
}

fn rms(a: &[f64], b: &[f64], keep: impl Fn(usize) -> bool) -> f64 {
    let (mut sum, mut count) = (0.0, 0);
    for i in (0..a.len()).filter(|&i| keep(i)) {
        sum += (a[i] - b[i]).powi(2);
        count += 1;
    }
    (sum / count as f64).sqrt()
}

fn smooth_image(values: &[f64], h: usize, w: usize, params: &FlowParams) -> (Vec<f64>, FlowReport) {
    let grid = ImageComplex::image(values, [h, w], 1, &GridParams::default()).unwrap();
    let (out, report) = grid.smooth(params, &NoControl).unwrap();
    let spatial = |c: &TriangleComplex| {
        c.coordinates()
            .chunks(3)
            .map(|p| [p[0], p[1]])
            .collect::<Vec<_>>()
    };
    assert_eq!(
        spatial(grid.complex()),
        spatial(out.complex()),
        "the grid stays a grid"
    );
    (out.values(), report)
}

fn anisotropic() -> FlowParams {
    FlowParams::for_method(FlowMethod::Anisotropic)
}

#[test]
fn flows_reduce_noise_on_a_smooth_image() {
    // Smooth at the scale of the default flows (periods of 75 and 95 samples): both flows
    // remove most of the noise. (The defaults are tuned for piecewise-smooth fields; finer
    // texture wants fewer steps.)
    let (h, w) = (48, 48);
    let (clean, noisy) = noisy_image(h, w, 0.2, 1, |x, y| {
        (x as f64 / 12.0).sin() * (y as f64 / 15.0).cos()
    });
    let before = rms(&noisy, &clean, |_| true);
    for params in [FlowParams::default(), anisotropic()] {
        let (smoothed, report) = smooth_image(&noisy, h, w, &params);
        let after = rms(&smoothed, &clean, |_| true);
        assert_eq!(report.steps, params.steps);
        assert!(
            after < 0.6 * before,
            "{:?}: RMS {before} -> {after}",
            params.method
        );
    }
}

#[test]
fn the_anisotropic_flow_keeps_a_step_edge_sharper() {
    let (h, w) = (32, 32);
    let (clean, noisy) = noisy_image(h, w, 0.25, 2, |x, _| if x < 16 { 0.0 } else { 1.0 });
    // Columns at least 4 away from the edge between columns 15 and 16.
    let flat = |i: usize| i % w + 3 < 16 || i % w > 18;
    let jump = |f: &[f64]| (0..h).map(|y| f[y * w + 16] - f[y * w + 15]).sum::<f64>() / h as f64;
    let (iso, _) = smooth_image(&noisy, h, w, &FlowParams::default());
    let (aniso, report) = smooth_image(&noisy, h, w, &anisotropic());
    assert!(report.edge_threshold.is_some_and(|l| l > 0.0));
    let noise = rms(&noisy, &clean, flat);
    let (iso_flat, aniso_flat) = (rms(&iso, &clean, flat), rms(&aniso, &clean, flat));
    let (iso_jump, aniso_jump) = (jump(&iso), jump(&aniso));
    eprintln!(
        "flat RMS {noise:.4} -> iso {iso_flat:.4}, aniso {aniso_flat:.4}; jump iso {iso_jump:.3}, aniso {aniso_jump:.3}"
    );
    assert!(aniso_flat < 0.5 * noise && iso_flat < 0.5 * noise);
    assert!(
        aniso_jump > iso_jump + 0.1,
        "jump iso {iso_jump}, aniso {aniso_jump}"
    );
    assert!(aniso_jump > 0.8);
}

#[test]
fn constant_fields_are_fixed_points() {
    let image = vec![0.7; 6 * 5 * 3];
    let volume = vec![-2.5; 4 * 4 * 3];
    for params in [
        FlowParams::default(),
        anisotropic(),
        FlowParams {
            operator: OperatorUpdate::Fixed,
            ..anisotropic()
        },
    ] {
        let grid = ImageComplex::image(&image, [6, 5], 3, &GridParams::default()).unwrap();
        let (out, _) = grid.smooth(&params, &NoControl).unwrap();
        assert_eq!(out.values(), grid.values());
        assert_eq!(out.complex(), grid.complex());
        let grid = VolumeComplex::volume(&volume, [4, 4, 3], 1, &GridParams::default()).unwrap();
        let (out, _) = grid.smooth(&params, &NoControl).unwrap();
        assert_eq!(out.complex(), grid.complex());
    }
}

#[test]
fn flows_are_deterministic_and_solvers_agree() {
    let (h, w) = (24, 20);
    let (_, noisy) = noisy_image(h, w, 0.3, 5, |x, y| ((x * y) as f64 / 40.0).sin());
    let cholesky = FlowParams {
        solver: LinearSolver::Cholesky,
        ..anisotropic()
    };
    let (a, ra) = smooth_image(&noisy, h, w, &cholesky);
    let (b, _) = smooth_image(&noisy, h, w, &cholesky);
    assert_eq!(a, b);
    assert_eq!(ra.solver, SolverUsed::Cholesky);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let (c, _) = pool.install(|| smooth_image(&noisy, h, w, &cholesky));
    assert_eq!(a, c, "one thread or many: the same bits");
    let cg = FlowParams {
        solver: LinearSolver::ConjugateGradient(CgParams {
            tolerance: 1e-12,
            max_iterations: 500,
        }),
        ..anisotropic()
    };
    let (d, rd) = smooth_image(&noisy, h, w, &cg);
    assert_eq!(rd.solver, SolverUsed::ConjugateGradient);
    assert_eq!(rd.iterations.len(), cg.steps);
    let error = a
        .iter()
        .zip(&d)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(error < 1e-8, "Cholesky and CG differ by {error}");
}

#[test]
fn progress_cancellation_and_failures_are_reported() {
    let (_, noisy) = noisy_image(8, 8, 0.3, 6, |_, _| 0.0);
    let grid = ImageComplex::image(&noisy, [8, 8], 1, &GridParams::default()).unwrap();
    let calls = std::sync::Mutex::new(Vec::new());
    let record = |done: usize, total: usize| {
        calls.lock().unwrap().push((done, total));
        done < 2
    };
    let params = FlowParams {
        steps: 4,
        ..FlowParams::default()
    };
    assert_eq!(
        grid.smooth(&params, &record).err(),
        Some(FieldError::Cancelled {
            steps_done: 2,
            steps_total: 4
        })
    );
    assert_eq!(*calls.lock().unwrap(), [(0, 4), (1, 4), (2, 4)]);
    calls.lock().unwrap().clear();
    let all = |done: usize, total: usize| {
        calls.lock().unwrap().push((done, total));
        true
    };
    assert!(grid.smooth(&params, &all).is_ok());
    assert_eq!(calls.lock().unwrap().len(), 5);

    let zero = FlowParams {
        time_step: 0.0,
        ..params
    };
    assert!(
        matches!(grid.smooth(&zero, &NoControl), Err(FieldError::Parameter(p)) if p.name == "time_step")
    );
    let all_fixed = FlowParams {
        fixed_coordinates: 3,
        ..params
    };
    assert!(matches!(
        field_flow(grid.complex(), &all_fixed, &NoControl),
        Err(FieldError::Parameter(_))
    ));
    let starved = FlowParams {
        solver: LinearSolver::ConjugateGradient(CgParams {
            tolerance: 1e-15,
            max_iterations: 1,
        }),
        ..params
    };
    assert!(matches!(
        grid.smooth(&starved, &NoControl),
        Err(FieldError::Solve {
            step: 0,
            source: crate::engine::linalg::SolveError::NotConverged { .. }
        })
    ));
    let none = FlowParams { steps: 0, ..params };
    assert_eq!(grid.smooth(&none, &NoControl).unwrap().0, grid);
}

#[test]
fn the_volume_flow_reduces_noise() {
    let size = 10;
    let mut rng = SplitMix64::new(8);
    let clean: Vec<f64> = (0..size * size * size)
        .map(|i| ((i % size) as f64 / 8.0).sin())
        .collect();
    let noisy: Vec<f64> = clean.iter().map(|v| v + rng.symmetric(0.4)).collect();
    let grid = VolumeComplex::volume(&noisy, [size; 3], 1, &GridParams::default()).unwrap();
    let cg = LinearSolver::ConjugateGradient(CgParams::default());
    for params in [
        FlowParams::default(),
        anisotropic(),
        FlowParams {
            solver: cg,
            ..anisotropic()
        },
    ] {
        let (out, report) = grid.smooth(&params, &NoControl).unwrap();
        let expected = if params.solver == cg {
            SolverUsed::ConjugateGradient
        } else {
            SolverUsed::Cholesky
        };
        assert_eq!(report.solver, expected);
        let (before, after) = (
            rms(&noisy, &clean, |_| true),
            rms(&out.values(), &clean, |_| true),
        );
        assert!(after < 0.5 * before, "{before} -> {after}");
    }
}

#[test]
fn general_complexes_flow_in_every_coordinate() {
    // A noisy sphere in R^3 as a complex: the isotropic flow shrinks it and smooths it; the
    // anisotropic flow (mean-curvature indicator, no chart) also runs.
    let mesh = octahedron_sphere(3);
    let mut rng = SplitMix64::new(4);
    let coordinates: Vec<f64> = mesh
        .positions()
        .iter()
        .flat_map(|p| p.map(|c| c * (1.0 + rng.symmetric(0.02))))
        .collect();
    let complex = TriangleComplex::new(3, coordinates, mesh.faces().to_vec(), &limits()).unwrap();
    let spread = |c: &TriangleComplex| {
        let radii: Vec<f64> = c
            .coordinates()
            .chunks(3)
            .map(|p| p.iter().map(|x| x * x).sum::<f64>().sqrt())
            .collect();
        let mean = radii.iter().sum::<f64>() / radii.len() as f64;
        (radii.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / radii.len() as f64).sqrt() / mean
    };
    for params in [
        FlowParams {
            time_step: 0.1,
            ..FlowParams::default()
        },
        FlowParams {
            time_step: 0.1,
            ..anisotropic()
        },
    ] {
        let out = field_flow(&complex, &params, &NoControl).unwrap();
        assert!(
            spread(&out.complex) < 0.7 * spread(&complex),
            "{:?}",
            params.method
        );
    }
}
