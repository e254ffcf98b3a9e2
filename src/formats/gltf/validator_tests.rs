//! The Khronos glTF validator on every GLB writer: [`rewrite_gltf_positions`] (smoothing),
//! [`augment_gltf`] and [`mesh_to_glb`] (curvature plots) and [`mesh_glb`].
//!
//! The validator is the npm package `gltf-validator`, installed by `.ci/run` (`npm ci` in
//! `tools/gltf-validator/`), which sets `BELTRAMI_GLTF_VALIDATOR` to its script
//! `tools/gltf-validator/validate.mjs`; without that variable the test says it was skipped.
//! By hand:
//!
//! ```sh
//! (cd tools/gltf-validator && npm ci)
//! BELTRAMI_GLTF_VALIDATOR=$PWD/tools/gltf-validator/validate.mjs \
//!     cargo test --release --lib validator -- --nocapture
//! ```
//!
//! Every plot is written with each [`PlotMaterial`] rule (`variants` adds
//! `KHR_materials_variants`, `variants` and `replace` `KHR_materials_unlit`) and a legend.
//!
//! Rules: outputs of the documents built in code must have zero errors (and their inputs
//! too, so that the check means something). Outputs of the shared glTF samples
//! (`../shared/data/gltf`, when present) may only have the errors their input already has
//! (some samples are invalid on purpose, e.g. `invalid/`, or have unnormalized skin weights):
//! for every error code, no more in the output than in the input.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use crate::formats::ReadLimits;
use crate::formats::gltf::positions::tests::{
    bend, box_doc, moved, quantized_doc, rewritten_samples, seam_doc, skinned_doc,
};
use crate::formats::gltf::positions::{GltfPositionsParams, rewrite_gltf_positions};
use crate::formats::gltf::prune;
use crate::formats::gltf::test_docs::{DocBuilder, color_by_axis, no_resources, square_doc};
use crate::formats::gltf::{
    ColorBy, Colormap, Legend, PlotMaterial, PlotStyle, VertexAttribute, augment_gltf, mesh_glb,
    mesh_to_glb,
};
use crate::formats::gltf::{GltfMeshes, read_gltf};

/// One file to validate and what its errors are checked against.
struct Case {
    name: String,
    file: PathBuf,
    input: Input,
    /// A smoothing rewrite: no warning or information (`UNUSED_OBJECT` among them) more than
    /// its input has, unless the document uses an extension the rewrite does not know (then
    /// its old accessors stay).
    rewrite: bool,
}

/// The input a case's file came from, which says what errors the file may have.
enum Input {
    /// Not a glTF document: the file must have no errors.
    NotGltf,
    /// A document built in code: it must have no errors, and the file neither.
    BuiltInCode(PathBuf),
    /// A shared sample: the file may have the errors the sample has, no more of each code.
    Sample(PathBuf),
}

impl Input {
    /// The input file, to be validated too.
    fn path(&self) -> Option<&Path> {
        match self {
            Input::NotGltf => None,
            Input::BuiltInCode(path) | Input::Sample(path) => Some(path),
        }
    }
}

/// The validator's JSON line for one file.
#[derive(Debug, Default)]
struct Report {
    errors: u64,
    error_codes: BTreeMap<String, u64>,
    /// Warnings and informations (severities 1 and 2) by code.
    other_codes: BTreeMap<String, u64>,
    first_errors: Vec<String>,
    failure: Option<String>,
}

fn run_validator(script: &Path, files: &[&Path]) -> BTreeMap<PathBuf, Report> {
    let mut reports = BTreeMap::new();
    // A few hundred files per process keeps the command line short.
    for chunk in files.chunks(200) {
        let out = std::process::Command::new("node")
            .arg(script)
            .arg("--json")
            .args(chunk)
            .output()
            .unwrap_or_else(|e| panic!("running node {}: {e}", script.display()));
        assert!(
            out.status.code().is_some_and(|c| c <= 1),
            "the validator failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        for line in String::from_utf8(out.stdout).unwrap().lines() {
            let v: Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line}"));
            let codes = |key: &str| -> BTreeMap<String, u64> {
                v[key]
                    .as_object()
                    .map(|m| {
                        m.iter()
                            .map(|(k, c)| (k.clone(), c.as_u64().unwrap_or(0)))
                            .collect()
                    })
                    .unwrap_or_default()
            };
            let mut other_codes = codes("warning_codes");
            other_codes.extend(codes("info_codes"));
            let report = Report {
                errors: v["errors"].as_u64().unwrap_or(0),
                error_codes: codes("error_codes"),
                other_codes,
                first_errors: v["first_errors"]
                    .as_array()
                    .map(|a| {
                        a.iter()
                            .filter_map(|s| s.as_str().map(String::from))
                            .collect()
                    })
                    .unwrap_or_default(),
                failure: v["failure"].as_str().map(String::from),
            };
            reports.insert(PathBuf::from(v["file"].as_str().unwrap()), report);
        }
    }
    reports
}

/// Whether a GLB declares only extensions the smoothing rewrite knows (so that it drops its
/// old accessors).
fn only_known_extensions(glb: &[u8]) -> bool {
    let json = crate::formats::gltf::container::split_container(glb)
        .unwrap()
        .json;
    serde_json::from_slice(json).is_ok_and(|doc| prune::only_known_extensions(&doc))
}

/// A per-vertex scalar and a colour for every mesh, as a curvature plot would have.
fn plot_inputs(meshes: &GltfMeshes) -> (Vec<Vec<VertexAttribute>>, Vec<ColorBy>) {
    let attributes = meshes
        .meshes
        .iter()
        .map(|m| {
            let mut x: Vec<f32> = m.mesh.positions.iter().map(|p| p[0] as f32).collect();
            x[0] = f32::NAN; // an undefined value: gets a _VALID companion
            vec![VertexAttribute {
                name: "_X".into(),
                components: 1,
                values: x,
            }]
        })
        .collect();
    let colors = color_by_axis(meshes, 1);
    (attributes, colors)
}

/// A plot style for every material rule, each with a legend (in `asset.extras`).
fn plot_styles() -> Vec<PlotStyle> {
    PlotMaterial::NAMES
        .iter()
        .map(|name| PlotStyle {
            colormap: Colormap::CoolWarm,
            material: name.parse().unwrap(),
            legend: Some(Legend {
                quantity: crate::formats::Quantity::MeanCurvature,
                range: Some((-1.0, 1.0)),
            }),
        })
        .collect()
}

/// Strips, fans and an interleaved POSITION + NORMAL view.
fn modes_doc() -> DocBuilder {
    let mut b = DocBuilder::new();
    b.strip_square();
    b.fan_square(|b| b.indices_u16(&[0, 1, 2, 3]));
    let (v, ip, inn) = b.interleaved_square();
    b.doc["bufferViews"][v]["target"] = json!(34962);
    let ii = b.indices_u32(&[0, 1, 2, 0, 2, 3]);
    b.mesh(
        "interleaved",
        vec![json!({"attributes": {"POSITION": ip, "NORMAL": inn}, "indices": ii})],
    );
    b
}

#[test]
fn glb_outputs_pass_the_khronos_validator() {
    let Some(script) = std::env::var_os("BELTRAMI_GLTF_VALIDATOR") else {
        eprintln!(
            "BELTRAMI_GLTF_VALIDATOR is not set (see .ci/run: npm ci in tools/gltf-validator); \
             the Khronos validator check was skipped"
        );
        return;
    };
    let script = PathBuf::from(script);
    // `BELTRAMI_GLTF_OUT_DIR` keeps the files for a look (the validator's full report, a
    // viewer); otherwise they go to a temporary folder that is removed after a success.
    let keep = std::env::var_os("BELTRAMI_GLTF_OUT_DIR").map(PathBuf::from);
    let dir = keep.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("beltrami-validator-{}", std::process::id()))
    });
    std::fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, bytes: &[u8]| {
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        path
    };
    let mut cases: Vec<Case> = Vec::new();

    // Documents built in code: the input, its smoothing rewrite and its curvature plot.
    let generated: Vec<(&str, Vec<u8>)> = vec![
        ("square.glb", square_doc().glb()),
        ("seam.glb", seam_doc().glb()),
        ("seam-data-uri.gltf", seam_doc().gltf_data_uri()),
        ("box-flat-shaded.glb", box_doc().glb()),
        ("skin-morph-animation.gltf", skinned_doc().gltf_data_uri()),
        ("quantized-and-sparse.glb", quantized_doc().glb()),
        ("strip-fan-interleaved.glb", modes_doc().glb()),
    ];
    for (name, input) in &generated {
        let input_path = write(name, input);
        // A file made from this document: its errors are checked against the document's.
        let case = |name: String, file: PathBuf, rewrite: bool| Case {
            name,
            file,
            input: Input::BuiltInCode(input_path.clone()),
            rewrite,
        };
        let meshes = read_gltf(input, &no_resources, &ReadLimits::default()).unwrap();
        let new = moved(&meshes, bend);
        for (params, what) in [
            (GltfPositionsParams::default(), "smoothed"),
            (
                GltfPositionsParams {
                    hard_edge_angle: std::f64::consts::PI,
                },
                "smoothed-welded-normals",
            ),
        ] {
            let out = rewrite_gltf_positions(input, &no_resources, &meshes, &new, &params)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            let file = write(&format!("{name}.{what}.glb"), &out);
            cases.push(case(format!("{name} {what}"), file, true));
        }
        let (attributes, colors) = plot_inputs(&meshes);
        for style in plot_styles() {
            let material = style.material.name();
            let plot = augment_gltf(
                input,
                &no_resources,
                &meshes,
                &attributes,
                Some(&colors),
                &style,
            )
            .unwrap_or_else(|e| panic!("{name} ({material}): {e}"));
            let file = write(&format!("{name}.plot-{material}.glb"), &plot);
            cases.push(case(
                format!("{name} curvature plot ({material})"),
                file,
                false,
            ));
        }
    }

    // Meshes that were not glTF: the curvature plot and the smoothing GLB.
    {
        use crate::engine::shapes::{height_field, octahedron_sphere};
        use crate::engine::{AnalysisParams, analyze_curvature};
        use crate::formats::Quantity;
        use crate::formats::gltf::{quantity_attribute, quantity_color};
        for (name, mesh) in [
            ("sphere", octahedron_sphere(3)),
            (
                "height-field",
                height_field(|x, y| 0.3 * x * y, 9, 1.0, 0.0, false, 1),
            ),
        ] {
            let analysis = analyze_curvature(mesh.clone(), &AnalysisParams::default()).unwrap();
            let attributes: Vec<VertexAttribute> = Quantity::ALL
                .iter()
                .filter_map(|&q| quantity_attribute(&analysis, q))
                .collect();
            let color = quantity_color(&analysis, Quantity::MeanCurvature, None);
            let normals: Vec<[f32; 3]> = (0..analysis.input_vertex_count())
                .map(|v| analysis.vertices.normals[analysis.welded_vertex(v)].map(|c| c as f32))
                .collect();
            let mut outputs: Vec<(String, Vec<u8>)> = plot_styles()
                .iter()
                .map(|style| {
                    let plot = mesh_to_glb(
                        mesh.positions(),
                        mesh.faces(),
                        &attributes,
                        color.as_ref(),
                        style,
                        Some(&normals),
                    );
                    (format!("plot-{}", style.material.name()), plot)
                })
                .collect();
            let glb = mesh_glb(mesh.positions(), mesh.faces()).unwrap();
            outputs.push(("smoothed".into(), glb));
            for (what, bytes) in outputs {
                cases.push(Case {
                    name: format!("{name} {what}"),
                    file: write(&format!("{name}.{what}.glb"), &bytes),
                    input: Input::NotGltf,
                    rewrite: false,
                });
            }
        }
        let points = mesh_to_glb(
            &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
            &[],
            &[],
            None,
            &PlotStyle::default(),
            None,
        );
        cases.push(Case {
            name: "points plot".into(),
            file: write("points.plot.glb", &points),
            input: Input::NotGltf,
            rewrite: false,
        });
    }

    // The shared samples: rewritten and plotted; their own errors are allowed.
    let samples = rewritten_samples().unwrap_or_default();
    for (name, path, meshes, _, glb) in &samples {
        let stem = name.replace(['/', '\\'], "__");
        // A file made from this sample: it may have the sample's errors.
        let case = |name: String, file: PathBuf, rewrite: bool| Case {
            name,
            file,
            input: Input::Sample(path.clone()),
            rewrite,
        };
        let file = write(&format!("{stem}.smoothed.glb"), glb);
        cases.push(case(format!("{name} smoothed"), file, true));
        let bytes = std::fs::read(path).unwrap();
        let resources = crate::formats::gltf::read::tests::sibling_resources(path);
        let (attributes, colors) = plot_inputs(meshes);
        for style in plot_styles() {
            let material = style.material.name();
            let Ok(plot) = augment_gltf(
                &bytes,
                &resources,
                meshes,
                &attributes,
                Some(&colors),
                &style,
            ) else {
                continue;
            };
            let file = write(&format!("{stem}.plot-{material}.glb"), &plot);
            cases.push(case(
                format!("{name} curvature plot ({material})"),
                file,
                false,
            ));
        }
    }
    if samples.is_empty() {
        eprintln!("no shared glTF samples: only the documents built in code were validated");
    }

    let mut files: Vec<&Path> = cases.iter().map(|c| c.file.as_path()).collect();
    files.extend(cases.iter().filter_map(|c| c.input.path()));
    files.sort();
    files.dedup();
    let reports = run_validator(&script, &files);
    let mut problems = Vec::new();
    for case in &cases {
        let out = &reports[&case.file];
        if let Some(f) = &out.failure {
            problems.push(format!("{}: not validated: {f}", case.name));
            continue;
        }
        let allowed = match &case.input {
            Input::Sample(path) => reports[path].error_codes.clone(),
            Input::BuiltInCode(path) => {
                let r = &reports[path];
                if r.errors > 0 {
                    problems.push(format!(
                        "{}: the input built in code has errors: {:?}",
                        case.name, r.first_errors
                    ));
                }
                BTreeMap::new()
            }
            Input::NotGltf => BTreeMap::new(),
        };
        let new: Vec<String> = out
            .error_codes
            .iter()
            .filter(|(code, n)| **n > allowed.get(*code).copied().unwrap_or(0))
            .map(|(code, n)| format!("{code} x{n}"))
            .collect();
        if !new.is_empty() {
            problems.push(format!(
                "{}: errors the input did not have: {new:?}; first errors: {:?}",
                case.name, out.first_errors
            ));
        }
        if case.rewrite
            && let Some(input) = case.input.path().map(|path| &reports[path])
        {
            let known = only_known_extensions(&std::fs::read(&case.file).unwrap());
            let more = |code: &str| {
                out.other_codes.get(code).copied().unwrap_or(0)
                    > input.other_codes.get(code).copied().unwrap_or(0)
            };
            // Documents built in code: no new warning or information at all. Shared samples:
            // no new UNUSED_OBJECT (other issues of theirs are not this check's business).
            let new: Vec<&String> = out
                .other_codes
                .keys()
                .filter(|code| more(code))
                .filter(|code| !matches!(case.input, Input::Sample(_)) || *code == "UNUSED_OBJECT")
                .filter(|code| known || *code != "UNUSED_OBJECT")
                .collect();
            if !new.is_empty() {
                problems.push(format!(
                    "{}: warnings or informations the input did not have: {new:?}",
                    case.name
                ));
            }
        }
    }
    let unused = |file: &Path| {
        reports[file]
            .other_codes
            .get("UNUSED_OBJECT")
            .copied()
            .unwrap_or(0)
    };
    let (sample_rewrites, sample_inputs): (u64, u64) = cases
        .iter()
        .filter(|c| c.rewrite && matches!(c.input, Input::Sample(_)))
        .map(|c| (unused(&c.file), c.input.path().map_or(0, unused)))
        .fold((0, 0), |(a, b), (c, d)| (a + c, b + d));
    eprintln!(
        "UNUSED_OBJECT in the smoothed shared samples: {sample_rewrites} (their inputs: \
         {sample_inputs})"
    );
    let total_errors: u64 = cases.iter().map(|c| reports[&c.file].errors).sum();
    eprintln!(
        "Khronos glTF validator: {} outputs checked ({} shared samples), {} errors in all, \
         every one inherited from its input",
        cases.len(),
        samples.len(),
        total_errors
    );
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    if keep.is_none() {
        std::fs::remove_dir_all(&dir).ok();
    }
}
