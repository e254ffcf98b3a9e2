//! Where the time goes: wall time of each stage of the curvature analysis on one octahedron
//! sphere, serial (one rayon thread) and parallel (all cores), best of a few runs.
//!
//! `cargo run --release --example stage_timings -- LEVELS [--json] [--cpu]` (9 levels: 1,048,578
//! vertices; `--cpu`: serial stages in on-CPU time of the thread, for a busy machine), or
//! `-- --mesh FILE [--json]` for the mesh of a file (OBJ, PLY, STL, OFF, or a GLB /
//! glTF with one mesh; read before timing, so only the engine is timed). With a file it also
//! times what one service request computes without HTTP (`request_json`, `request_npz`: the
//! job's read + analyse and the rendering, default quantities).
//! `full_set` is the set the speed target names (topology, `L`, areas, `K`, normals, `H`,
//! `K_G`, `k1`, `k2`, `e1`, `e2`); `full_analysis` is what the CLI and the service run (weld,
//! topology, the per-vertex pass and the summary, no `L`).
//! `--only STAGE` times one stage alone (for `perf`), `--runs N` takes the best of N (5),
//! `--threads N` runs with N threads only (0: all cores).
//! Each stage also reports its **peak heap**: the most bytes it had in use beyond those in use
//! before it (counted by this binary's allocator), its outputs included (for `weld` and
//! `full_analysis` also the copy of the mesh they consume), against the mesh's own positions
//! and faces.
//! `benches/compare_libigl.py` runs it next to libigl, `benches/service_bench.py` next to the
//! CLI and the HTTP service; the criterion benchmark (`cargo bench --bench curvature`) gives
//! the same stages with statistics.

use std::alloc::{GlobalAlloc, Layout};
use std::sync::atomic::AtomicUsize;
use std::sync::atomic::Ordering::Relaxed;
use std::time::{Duration, Instant};

use beltrami::engine::TriMesh;
use beltrami::engine::mesh::weld::weld;
use beltrami::engine::mesh::{Topology, WeldMode};
use beltrami::engine::operators::curvature::{
    CurvatureParams, vertex_curvatures, vertex_curvatures_and_laplacian,
    vertex_curvatures_one_by_one,
};
use beltrami::engine::operators::face_terms::face_terms;
use beltrami::engine::operators::laplacian::{cotan_laplacian, laplacian_pattern};
use beltrami::engine::operators::summary::mesh_summary;
use beltrami::engine::shapes::octahedron_sphere;
use beltrami::engine::{AnalysisParams, analyze_curvature};
use beltrami::formats::gltf::read_gltf;
use beltrami::formats::read_mesh;
use beltrami::formats::sniff::sniff;
use beltrami::formats::{MeshFormat, ReadLimits};
use beltrami::pipeline::{
    Control, CurvatureJobParams, Input, Limits, Representation, Task, render, run,
};

/// The binary's allocator, the system one as the CLI and the service run on, wrapped to count
/// the bytes in use (two relaxed atomic adds per allocation, next to nothing here: the stages
/// allocate few, large blocks).
#[global_allocator]
static ALLOCATOR: Counting<std::alloc::System> = Counting(std::alloc::System);

/// Heap bytes in use, and their high-water mark since [`PeakHeap::start`].
static HEAP_IN_USE: AtomicUsize = AtomicUsize::new(0);
static HEAP_PEAK: AtomicUsize = AtomicUsize::new(0);

/// A global allocator that counts the bytes `A` has handed out and not taken back.
struct Counting<A>(A);

impl<A> Counting<A> {
    fn grew(&self, bytes: usize) {
        let now = HEAP_IN_USE.fetch_add(bytes, Relaxed) + bytes;
        HEAP_PEAK.fetch_max(now, Relaxed);
    }
}

// SAFETY: every call is forwarded to `A` unchanged; the counters only observe sizes.
unsafe impl<A: GlobalAlloc> GlobalAlloc for Counting<A> {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's contract, passed on.
        let p = unsafe { self.0.alloc(layout) };
        if !p.is_null() {
            self.grew(layout.size());
        }
        p
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: as above.
        let p = unsafe { self.0.alloc_zeroed(layout) };
        if !p.is_null() {
            self.grew(layout.size());
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { self.0.dealloc(ptr, layout) };
        HEAP_IN_USE.fetch_sub(layout.size(), Relaxed);
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: as above.
        let p = unsafe { self.0.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            HEAP_IN_USE.fetch_sub(layout.size(), Relaxed);
            self.grew(new_size);
        }
        p
    }
}

/// The largest number of heap bytes a stage had in use beyond those in use when it started
/// (its outputs, while alive, included).
struct PeakHeap(usize);

impl PeakHeap {
    fn start() -> Self {
        let now = HEAP_IN_USE.load(Relaxed);
        HEAP_PEAK.store(now, Relaxed);
        Self(now)
    }
    fn extra_bytes(&self) -> usize {
        HEAP_PEAK.load(Relaxed).saturating_sub(self.0)
    }
}

/// Seconds the calling thread has spent on a CPU (Linux `schedstat`), or `None` elsewhere.
fn thread_cpu_seconds() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// With `--cpu`, serial stages report the worker thread's on-CPU time instead of wall time:
/// a figure that other processes on a busy machine do not inflate (much: caches are shared).
/// The kernel updates it at scheduler ticks, so it is good to a few ms: for large meshes.
static CPU_CLOCK: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Best wall time (or, see [`CPU_CLOCK`], on-CPU time) of `runs` calls; `prepare` runs
/// untimed before each call.
fn best<I, T>(runs: usize, mut prepare: impl FnMut() -> I, mut f: impl FnMut(I) -> T) -> f64 {
    let cpu = CPU_CLOCK.load(std::sync::atomic::Ordering::Relaxed);
    (0..runs)
        .map(|_| {
            let input = prepare();
            let c = if cpu { thread_cpu_seconds() } else { None };
            let t = Instant::now();
            let out = f(input);
            let elapsed = match (c, thread_cpu_seconds().filter(|_| cpu)) {
                (Some(a), Some(b)) => b - a,
                _ => t.elapsed().as_secs_f64(),
            };
            drop(std::hint::black_box(out));
            elapsed
        })
        .fold(f64::INFINITY, f64::min)
}

/// The mesh of a file, read with the engine's readers (the first mesh of a glTF).
fn read_file(path: &str) -> TriMesh {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let format = sniff(&bytes).unwrap_or_else(|| panic!("{path}: unrecognised format"));
    let limits = ReadLimits::default();
    let mesh = match format {
        MeshFormat::Glb | MeshFormat::Gltf => {
            let mut meshes = read_gltf(&bytes, &|_| None, &limits)
                .unwrap_or_else(|e| panic!("{path}: {e}"))
                .meshes;
            assert!(!meshes.is_empty(), "{path}: no mesh");
            meshes.swap_remove(0).mesh
        }
        _ => read_mesh(&bytes, format, &limits).unwrap_or_else(|e| panic!("{path}: {e}")),
    };
    TriMesh::new(mesh.positions, mesh.triangles).unwrap_or_else(|e| panic!("{path}: {e}"))
}

const MIB: f64 = (1u64 << 20) as f64;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let file = args
        .iter()
        .position(|a| a == "--mesh")
        .map(|i| args.get(i + 1).expect("--mesh FILE").clone());
    let levels: u32 = args.first().and_then(|s| s.parse().ok()).unwrap_or(9);
    let json = args.iter().any(|a| a == "--json");
    let flag = |name: &str| {
        args.iter().position(|a| a == name).map(|i| {
            args.get(i + 1)
                .unwrap_or_else(|| panic!("{name} VALUE"))
                .clone()
        })
    };
    // `--only STAGE`: time that stage alone (for a profiler); `--runs N`: best of N.
    let only = flag("--only");
    let runs: usize = flag("--runs").map_or(5, |r| r.parse().expect("--runs N"));
    let thread_counts: Vec<usize> = match flag("--threads") {
        Some(t) => vec![t.parse().expect("--threads N (0: all cores)")],
        None => vec![1, 0],
    };
    let mesh = match &file {
        Some(path) => read_file(path),
        None => octahedron_sphere(levels),
    };
    // For a file, also the service's whole per-request computation on its bytes.
    let request = file.as_ref().map(|path| {
        let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"));
        Input {
            format: sniff(&bytes).expect("sniffed above"),
            body: bytes.into(),
            resources: Default::default(),
            hold: Default::default(),
        }
    });
    let n = mesh.vertex_count();
    // What the mesh itself occupies: f64 positions and u32 triangles.
    let mesh_bytes = std::mem::size_of_val(mesh.positions()) + std::mem::size_of_val(mesh.faces());
    let topology = Topology::new(&mesh);
    let params = CurvatureParams::default();
    let vertices = vertex_curvatures(&mesh, &topology, &params);
    let mut report = Vec::new();
    for threads in thread_counts {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let label = if threads == 1 { "serial" } else { "parallel" };
        CPU_CLOCK.store(
            threads == 1 && args.iter().any(|a| a == "--cpu"),
            std::sync::atomic::Ordering::Relaxed,
        );
        let stages = pool.install(|| {
            let none = || ();
            let mut stages = Vec::new();
            let mut stage = |name: &'static str, time: &mut dyn FnMut() -> f64| {
                if only.as_deref().is_none_or(|o| o == name) {
                    let peak = PeakHeap::start();
                    let seconds = time();
                    stages.push((name, seconds, peak.extra_bytes()));
                }
            };
            stage("weld", &mut || {
                best(runs, || mesh.clone(), |m| weld(m, WeldMode::Exact).unwrap())
            });
            stage("topology", &mut || {
                best(runs, none, |_| Topology::new(&mesh))
            });
            stage("face_terms", &mut || {
                best(runs, none, |_| {
                    face_terms(&mesh, params.ring.degenerate_tolerance)
                })
            });
            stage("vertex_curvatures", &mut || {
                best(runs, none, |_| vertex_curvatures(&mesh, &topology, &params))
            });
            // The same pass without the lane kernel (one vertex at a time): what the lanes gain.
            stage("vertex_curvatures_one_by_one", &mut || {
                best(runs, none, |_| {
                    vertex_curvatures_one_by_one(&mesh, &topology, &params)
                })
            });
            // The same pass without the direction fit: what the fit costs.
            stage("vertex_curvatures_no_directions", &mut || {
                let params = CurvatureParams {
                    principal_directions: false,
                    ..params
                };
                best(runs, none, |_| vertex_curvatures(&mesh, &topology, &params))
            });
            stage("vertex_curvatures_and_laplacian", &mut || {
                best(runs, none, |_| {
                    vertex_curvatures_and_laplacian(&mesh, &topology, &params)
                })
            });
            // The sparsity pattern of `L` alone (its share of the stage above).
            stage("laplacian_pattern", &mut || {
                best(runs, none, |_| laplacian_pattern(&topology))
            });
            stage("summary", &mut || {
                best(runs, none, |_| {
                    mesh_summary(&mesh, &topology, &vertices, 1e-12)
                })
            });
            stage("full_analysis", &mut || {
                best(
                    runs,
                    || mesh.clone(),
                    |m| analyze_curvature(m, &AnalysisParams::default()).unwrap(),
                )
            });
            // The full set: what libigl's partial set computes (L, areas, normals,
            // Gaussian curvature) plus K, H, k1, k2, e1, e2, from the faces up (topology
            // included; no weld, no summary).
            stage("full_set", &mut || {
                best(runs, none, |_| {
                    let topology = Topology::new(&mesh);
                    let out = vertex_curvatures_and_laplacian(&mesh, &topology, &params);
                    (topology, out)
                })
            });
            stage("cotan_laplacian_csr", &mut || {
                best(runs, none, |_| {
                    cotan_laplacian(&mesh, &topology, &params.ring)
                })
            });
            if let Some(input) = &request {
                // What one service request computes, without HTTP: the job's read + analyse
                // and the JSON (or .npz) rendering, with the default quantities.
                let job = Task::Curvature(CurvatureJobParams::default());
                let run_job = |representation| {
                    let output = run(
                        input,
                        &job,
                        &Limits::default(),
                        &Control::default(),
                        Duration::ZERO,
                    )
                    .unwrap_or_else(|_| panic!("the file does not compute"));
                    render(&output, &job, representation).expect("renders")
                };
                stage("request_json", &mut || {
                    best(runs, none, |_| run_job(Representation::Json))
                });
                stage("request_npz", &mut || {
                    best(runs, none, |_| run_job(Representation::Npz))
                });
            }
            stages
        });
        report.push((label, pool.current_num_threads(), stages));
    }
    if json {
        let modes: Vec<String> = report
            .iter()
            .map(|(label, threads, stages)| {
                let fields: Vec<String> = stages
                    .iter()
                    .map(|(k, t, peak)| format!("\"{k}_s\":{t},\"{k}_peak_heap_bytes\":{peak}"))
                    .collect();
                format!("\"{label}\":{{\"threads\":{threads},{}}}", fields.join(","))
            })
            .collect();
        println!(
            "{{\"vertices\":{n},\"faces\":{},\"mesh_bytes\":{mesh_bytes},{}}}",
            mesh.face_count(),
            modes.join(",")
        );
        return;
    }
    println!(
        "{n} vertices, {} faces, best of {runs}; peak heap: the most bytes a stage had in use \
         beyond those before it, against the mesh's positions and faces ({:.1} MiB)",
        mesh.face_count(),
        mesh_bytes as f64 / MIB
    );
    for (label, threads, stages) in report {
        println!("{label} ({threads} threads):");
        for (name, t, peak) in stages {
            println!(
                "  {name:<20} {:>8.1} ms  {:>6.2} M vertices/s  peak heap {:>7.1} MiB ({:.1}x the mesh)",
                1e3 * t,
                n as f64 / t / 1e6,
                peak as f64 / MIB,
                peak as f64 / mesh_bytes as f64
            );
        }
    }
}
