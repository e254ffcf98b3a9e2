//! Engine throughput on octahedron spheres (65k, 262k and 1M vertices): every stage of the
//! curvature analysis, serial (one rayon thread) and parallel (all cores).
//!
//! `cargo bench --bench curvature` (criterion). Set `BELTRAMI_BENCH_LEVELS=7,8` to choose the
//! subdivision levels (7: 65,538 vertices, 8: 262,146, 9: 1,048,578; default 7,8,9).
//! The side-by-side comparison with libigl is `benches/compare_libigl.py`.

use std::time::Duration;

use beltrami::engine::mesh::weld::weld;
use beltrami::engine::mesh::{Topology, WeldMode};
use beltrami::engine::operators::curvature::{
    CurvatureParams, vertex_curvatures, vertex_curvatures_and_laplacian,
};
use beltrami::engine::operators::laplacian::{cotan_laplacian, vertex_areas};
use beltrami::engine::shapes::octahedron_sphere;
use beltrami::engine::{AnalysisParams, analyze_curvature};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};

fn levels() -> Vec<u32> {
    std::env::var("BELTRAMI_BENCH_LEVELS")
        .ok()
        .map(|s| s.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![7, 8, 9])
}

fn stages(c: &mut Criterion) {
    let serial = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let parallel = rayon::ThreadPoolBuilder::new().build().unwrap();
    for levels in levels() {
        let mesh = octahedron_sphere(levels);
        let n = mesh.vertex_count();
        let topology = Topology::new(&mesh);
        let params = CurvatureParams::default();
        let mut group = c.benchmark_group(format!("sphere_{n}"));
        group
            .throughput(Throughput::Elements(n as u64))
            .sample_size(10)
            .warm_up_time(Duration::from_millis(500))
            .measurement_time(Duration::from_secs(if n > 500_000 { 8 } else { 3 }));
        for (mode, pool) in [("serial", &serial), ("parallel", &parallel)] {
            group.bench_function(BenchmarkId::new("full_analysis", mode), |b| {
                b.iter(|| {
                    pool.install(|| {
                        analyze_curvature(mesh.clone(), &AnalysisParams::default()).unwrap()
                    })
                })
            });
            // The full set: topology, then the curvatures and L in one pass.
            group.bench_function(BenchmarkId::new("full_set", mode), |b| {
                b.iter(|| {
                    pool.install(|| {
                        let topology = Topology::new(&mesh);
                        let out = vertex_curvatures_and_laplacian(&mesh, &topology, &params);
                        (topology, out)
                    })
                })
            });
            group.bench_function(BenchmarkId::new("weld_exact", mode), |b| {
                b.iter(|| pool.install(|| weld(mesh.clone(), WeldMode::Exact).unwrap()))
            });
            group.bench_function(BenchmarkId::new("topology", mode), |b| {
                b.iter(|| pool.install(|| Topology::new(&mesh)))
            });
            group.bench_function(BenchmarkId::new("vertex_curvatures", mode), |b| {
                b.iter(|| pool.install(|| vertex_curvatures(&mesh, &topology, &params)))
            });
            group.bench_function(BenchmarkId::new("cotan_laplacian", mode), |b| {
                b.iter(|| pool.install(|| cotan_laplacian(&mesh, &topology, &params.ring)))
            });
            group.bench_function(BenchmarkId::new("mixed_areas", mode), |b| {
                b.iter(|| pool.install(|| vertex_areas(&mesh, &topology, &params.ring)))
            });
        }
        group.bench_function("mesh_clone_baseline", |b| b.iter(|| mesh.clone()));
        group.finish();
    }
}

criterion_group!(benches, stages);
criterion_main!(benches);
