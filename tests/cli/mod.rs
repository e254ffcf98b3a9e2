//! `beltrami curvature` and `beltrami generate` as a pipeline would call them.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

mod smooth_ply;

fn beltrami() -> Command {
    Command::new(env!("CARGO_BIN_EXE_beltrami"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("beltrami-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// [`scratch`] path `name`, written with `contents`.
fn scratch_with(name: &str, contents: impl AsRef<[u8]>) -> PathBuf {
    let path = scratch(name);
    std::fs::write(&path, contents).unwrap();
    path
}

/// `beltrami ARGS INPUT -o OUTPUT`.
fn run_to(args: &[&str], input: &Path, output: &Path) -> Output {
    beltrami()
        .args(args)
        .arg(input)
        .arg("-o")
        .arg(output)
        .output()
        .unwrap()
}

/// Asserts that a run was refused as bad input (exit 2; `case` says which run in a failure) and
/// returns what it wrote on stderr.
fn refusal(out: &Output, case: &str) -> String {
    assert_eq!(out.status.code(), Some(2), "{case}");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Fails with the command's standard error unless it exited 0.
fn assert_success(out: &Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn run_json(args: &[&str]) -> Value {
    let out = beltrami().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("valid JSON")
}

/// `beltrami generate sphere --levels LEVELS -o NAME` (in the scratch folder): its path.
fn generate_sphere(levels: &str, name: &str) -> PathBuf {
    let obj = scratch(name);
    let status = beltrami()
        .args(["generate", "sphere", "--levels", levels, "-o"])
        .arg(&obj)
        .status()
        .unwrap();
    assert!(status.success());
    obj
}

#[test]
fn sphere_round_trip_through_obj_and_json() {
    let obj = generate_sphere("3", "sphere.obj");
    let json = run_json(&["curvature", obj.to_str().unwrap()]);
    assert_eq!(json["vertex_count"], 258);
    assert_eq!(json["face_count"], 512);
    assert_eq!(json["dimension"], 3);
    for field in [
        "mean_curvature",
        "gaussian_curvature",
        "k1",
        "k2",
        "normals",
        "principal_direction_1",
        "principal_direction_2",
        "mean_curvature_normal",
        "mixed_area",
        "vertex_status",
    ] {
        assert_eq!(json[field].as_array().unwrap().len(), 258, "{field}");
    }
    for h in json["mean_curvature"].as_array().unwrap() {
        assert!((h.as_f64().unwrap() - 1.0).abs() < 0.01);
    }
    let n0 = json["normals"][0].as_array().unwrap();
    assert_eq!(n0.len(), 3);
    let summary = &json["summary"];
    assert_eq!(summary["euler_characteristic"], 2);
    assert!(summary["gauss_bonnet_residual"].as_f64().unwrap().abs() < 1e-9);
    let area = summary["total_area"].as_f64().unwrap();
    assert!(area < 4.0 * std::f64::consts::PI && area > 0.98 * 4.0 * std::f64::consts::PI);
    let counts = summary["status_counts"].as_object().unwrap();
    let total: u64 = counts.values().map(|v| v.as_u64().unwrap()).sum();
    assert_eq!(total, 258);
}

#[test]
fn open_mesh_gets_nulls_with_reasons_in_input_order() {
    // A unit square of 4 triangles around a centre vertex, written with a quad and a
    // duplicated position (vertex 6 repeats vertex 1): values come back for all 6 `v` lines.
    let obj = scratch_with(
        "square.obj",
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 0.5 0.1\nv 1 0 0\n\
         f 1 6 5\nf 2 3 5\nf 3 4 5\nf 4 1 5\n",
    );
    let json = run_json(&[
        "curvature",
        obj.to_str().unwrap(),
        "--quantities",
        "mean_curvature,vertex_status,normals",
    ]);
    // The apex of a pyramid concentrates Gaussian curvature: H^2 < K there, clamped (eq. 10).
    assert_eq!(
        json["vertex_status"],
        serde_json::json!([
            "boundary", "boundary", "boundary", "boundary", "clamped", "boundary"
        ])
    );
    let h = json["mean_curvature"].as_array().unwrap();
    assert!(h[0].is_null() && h[5].is_null());
    assert!(
        h[4].as_f64().unwrap() > 0.0,
        "a peak along the normal is sphere-like: H > 0"
    );
    assert_eq!(
        json["normals"][1], json["normals"][5],
        "welded copies share values"
    );
    assert!(json.get("k1").is_none(), "only the requested quantities");
    assert_eq!(json["summary"]["merged_vertices"], 1);
}

#[test]
fn bad_input_names_the_line_and_exits_2() {
    let obj = scratch_with("bad.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n");
    let out = beltrami().arg("curvature").arg(&obj).output().unwrap();
    let err = refusal(&out, "bad.obj");
    assert!(err.contains("line 5") && err.contains('9'), "{err}");

    let out = beltrami()
        .args(["curvature", "--quantities", "k3"])
        .arg(&obj)
        .output()
        .unwrap();
    assert!(refusal(&out, "--quantities k3").contains("unknown quantity 'k3'"));

    let missing = scratch("missing.obj");
    let out = beltrami().arg("curvature").arg(&missing).output().unwrap();
    assert_eq!(out.status.code(), Some(1));

    let stl = scratch_with("mesh.xyz", "solid");
    let out = beltrami().arg("curvature").arg(&stl).output().unwrap();
    assert!(refusal(&out, "mesh.xyz").contains("unsupported mesh format"));
}

#[test]
fn limit_flags_bound_the_input() {
    // Mesh limits on curvature and smooth: over them, exit 2 naming the limit; at them, a
    // result.
    let obj = scratch_with(
        "four.obj",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\n",
    );
    for (command, flag, value, message) in [
        ("curvature", "--max-vertices", "3", "more than 3 vertices"),
        ("curvature", "--max-faces", "1", "more than 1 triangles"),
        ("smooth", "--max-vertices", "3", "more than 3 vertices"),
    ] {
        let out = beltrami()
            .args([command, flag, value])
            .arg(&obj)
            .output()
            .unwrap();
        let err = refusal(&out, &format!("{command} {flag}"));
        assert!(err.contains(message), "{command} {flag}: {err}");
    }
    let json = run_json(&["curvature", "--max-vertices", "4", obj.to_str().unwrap()]);
    assert_eq!(json["vertex_count"], 4);

    // Field limits on field-smooth, from the PNG header: 12 x 16 grey is 192 samples.
    use beltrami::formats::png::{PngLayout, write_png};
    let layout = PngLayout::new(12, 16, 1, 8);
    let values: Vec<f64> = (0..layout.sample_count())
        .map(|i| (i % 256) as f64)
        .collect();
    let png = scratch_with("limited_field.png", write_png(&layout, &values).unwrap());
    let output = scratch("limited_field_out.png");
    for (flag, value, message) in [
        ("--max-field-samples", "191", "max_field_samples = 191"),
        ("--max-field-values", "191", "max_field_values = 191"),
    ] {
        let out = run_to(&["field-smooth", flag, value], &png, &output);
        let err = refusal(&out, flag);
        assert!(
            err.contains(message) && err.contains("192"),
            "{flag}: {err}"
        );
    }
    let out = run_to(
        &["field-smooth", "--max-field-samples", "192"],
        &png,
        &output,
    );
    assert_success(&out);
}

#[test]
fn every_input_format_and_output_format_from_the_extension() {
    // One tetrahedron in four formats; the PLY/OFF/JSON vertex order is the records' order,
    // STL's is the facet corners' (3 per facet, welded for the geometry).
    let positions = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    let faces = [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]];
    let v = |i: usize| {
        format!(
            "{} {} {}",
            positions[i][0], positions[i][1], positions[i][2]
        )
    };
    let mut ply = String::from(
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 4\nproperty list uchar int vertex_indices\nend_header\n",
    );
    let mut off = String::from("OFF\n4 4 0\n");
    for i in 0..4 {
        ply += &format!("{}\n", v(i));
        off += &format!("{}\n", v(i));
    }
    let mut stl = String::from("solid t\n");
    for f in &faces {
        ply += &format!("3 {} {} {}\n", f[0], f[1], f[2]);
        off += &format!("3 {} {} {}\n", f[0], f[1], f[2]);
        stl += "facet normal 0 0 0\nouter loop\n";
        for &i in f {
            stl += &format!("vertex {}\n", v(i));
        }
        stl += "endloop\nendfacet\n";
    }
    stl += "endsolid t\n";
    let json = serde_json::json!({ "vertices": positions, "faces": faces }).to_string();
    for (name, text, vertex_count) in [
        ("t.ply", ply, 4),
        ("t.off", off, 4),
        ("t.stl", stl, 12),
        ("t.json", json, 4),
    ] {
        let path = scratch_with(name, text);
        let result = run_json(&["curvature", path.to_str().unwrap()]);
        assert_eq!(result["vertex_count"], vertex_count, "{name}");
        assert_eq!(result["summary"]["euler_characteristic"], 2, "{name}");
        let h = result["mean_curvature"].as_array().unwrap();
        assert!(
            h.iter().all(|x| x.as_f64().unwrap() > 0.0),
            "{name}: outward winding, H > 0"
        );
        for (ext, magic) in [("npz", &b"PK"[..]), ("glb", &b"glTF"[..])] {
            let out = scratch(&format!("{name}.{ext}"));
            let run = run_to(&["curvature"], &path, &out);
            assert!(run.status.success(), "{name} -> {ext}");
            assert!(
                std::fs::read(&out).unwrap().starts_with(magic),
                "{name} -> {ext}"
            );
        }
    }
    let out = beltrami()
        .args(["curvature", "-o"])
        .arg(scratch("x.vtk"))
        .arg(scratch("t.ply"))
        .output()
        .unwrap();
    assert!(refusal(&out, "-o x.vtk").contains("unsupported output format"));
}

/// The smoothing tests' noisy cube (8 x 8 cells a side, normal noise 0.02) and its OBJ, written
/// to `scratch(name)`.
fn noisy_cube_obj(name: &str) -> (beltrami::engine::TriMesh, PathBuf) {
    use beltrami::engine::shapes::{cube, with_normal_noise};
    let noisy = with_normal_noise(&cube(8, 0.5), 0.02, 3);
    let mut bytes = Vec::new();
    beltrami::formats::obj::write_obj(&mut bytes, &noisy).unwrap();
    (noisy, scratch_with(name, bytes))
}

/// `beltrami smooth ARGS` from `input` (the OBJ of `noisy`) to `output`, read back as `format`,
/// and the same flow through the library (`params`, which must say what `args` say) on the
/// same (already welded) mesh: `(written, the library's result)`.
fn smooth_by_cli_and_library(
    args: &[&str],
    (noisy, input): (&beltrami::engine::TriMesh, &Path),
    (output, format): (&Path, beltrami::formats::MeshFormat),
    params: &beltrami::engine::smoothing::SmoothParams,
) -> (
    beltrami::formats::ReadMesh,
    beltrami::engine::smoothing::Smoothed,
) {
    use beltrami::engine::mesh::Topology;
    use beltrami::formats::ReadLimits;
    assert_success(&run_to(args, input, output));
    let bytes = std::fs::read(output).unwrap();
    let written = beltrami::formats::read_mesh(&bytes, format, &ReadLimits::default()).unwrap();
    let topology = Topology::new(noisy);
    let expected = beltrami::engine::smoothing::smooth_surface(noisy, &topology, params, &());
    (written, expected.unwrap())
}

#[test]
fn smooth_writes_the_requested_format_and_matches_the_library() {
    use beltrami::engine::smoothing::{SmoothMethod, SmoothParams};
    use beltrami::formats::MeshFormat;
    let (noisy, input) = noisy_cube_obj("noisy_cube.obj");
    let output = scratch("smoothed_cube.off");
    let args = [
        "smooth",
        "--method",
        "anisotropic",
        "--steps",
        "3",
        "--min-weight",
        "-0.05",
    ];
    // The same flow through the library, on the same (already welded) mesh.
    let params = SmoothParams {
        method: SmoothMethod::Anisotropic,
        steps: 3,
        weights: beltrami::engine::smoothing::WeightParams {
            min_weight: -0.05,
            ..Default::default()
        },
        ..Default::default()
    };
    let (written, expected) =
        smooth_by_cli_and_library(&args, (&noisy, &input), (&output, MeshFormat::Off), &params);
    assert_eq!(written.positions, expected.positions);
    assert_eq!(written.triangles, noisy.faces());
    // A bad output extension is a usage error (exit 2) naming the rule.
    let out = beltrami()
        .arg("smooth")
        .arg(&input)
        .args(["-o", "x.txt"])
        .output()
        .unwrap();
    assert!(refusal(&out, "-o x.txt").contains(".obj"));
}

#[test]
fn field_smooth_keeps_the_png_layout_and_converts_or_refuses_another_extension() {
    use beltrami::formats::FieldLimits;
    use beltrami::formats::npy::{Dtype, Layout, read_npy, write_npy};
    use beltrami::formats::png::{PngLayout, read_png, write_png};
    let layout = PngLayout::new(12, 16, 2, 16);
    let values: Vec<f64> = (0..layout.sample_count())
        .map(|i| ((i * 7919) % 65536) as f64)
        .collect();
    let input = scratch_with("noisy_field.png", write_png(&layout, &values).unwrap());
    let smooth_to = |output: &Path| {
        let out = run_to(
            &["field-smooth", "--method", "anisotropic", "--steps", "2"],
            &input,
            output,
        );
        assert_success(&out);
    };
    let output = scratch("smoothed_field.png");
    smooth_to(&output);
    let back = read_png(&std::fs::read(&output).unwrap(), &FieldLimits::default()).unwrap();
    assert_eq!(back.layout, layout);
    // Another extension is a conversion where one exists: the PNG's smoothed field as float64
    // .npy, unrounded (the PNG is the same values rounded).
    let as_npy = scratch("smoothed_field.npy");
    smooth_to(&as_npy);
    let npy = read_npy(
        &std::fs::read(&as_npy).unwrap(),
        Layout::Auto,
        &FieldLimits::default(),
    )
    .unwrap();
    assert_eq!(
        (npy.shape.as_slice(), npy.dtype),
        ([12, 16, 2].as_slice(), Dtype::F8)
    );
    let rounded: Vec<f64> = npy
        .values
        .iter()
        .map(|v| v.round().clamp(0.0, 65535.0))
        .collect();
    assert_eq!(rounded, back.values);
    assert!(npy.values.iter().any(|v| v.fract() != 0.0), "unrounded");
    // ... and that .npy (float64) has no PNG bit depth; a uint8 one does.
    let refused = |args: &[&std::ffi::OsStr], needle: &str| {
        let out = beltrami().arg("field-smooth").args(args).output().unwrap();
        let stderr = refusal(&out, needle);
        assert!(stderr.contains(needle), "{stderr}");
    };
    let os = |s: &str| std::ffi::OsString::from(s);
    refused(&[as_npy.as_os_str(), &os("-o"), &os("x.png")], "float64");
    refused(&[input.as_os_str(), &os("-o"), &os("x.json")], "not .json");
    refused(
        &[input.as_os_str(), &os("-o"), &os("x.txt")],
        ".png, .npy or .json",
    );
    let bytes_npy = scratch("bytes.npy");
    let bytes: Vec<f64> = (0..8 * 9 * 3).map(|i| ((i * 37) % 256) as f64).collect();
    std::fs::write(
        &bytes_npy,
        write_npy(&[8, 9, 3], Dtype::U1, false, &bytes).unwrap(),
    )
    .unwrap();
    let as_png = scratch("bytes.png");
    assert_success(&run_to(&["field-smooth"], &bytes_npy, &as_png));
    let png = read_png(&std::fs::read(&as_png).unwrap(), &FieldLimits::default()).unwrap();
    assert_eq!(png.layout, PngLayout::new(8, 9, 3, 8));
}

/// `field-smooth` on a palette PNG without PLTE is a bad-input exit (2) naming the palette,
/// not a panic (101).
#[test]
fn field_smooth_refuses_a_palette_png_without_its_palette() {
    let hex = "89504e470d0a1a0a0000000d49484452000000040000000408030000009e2f6e4c0000000b49444154789c6360c00400001400017dfe1eee0000000049454e44ae426082";
    let bytes: Vec<u8> = (0..hex.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
        .collect();
    let input = scratch_with("no_plte.png", bytes);
    let out = run_to(&["field-smooth"], &input, &scratch("no_plte_out.png"));
    let stderr = refusal(&out, "no_plte.png");
    assert!(stderr.contains("PLTE"), "{stderr}");
}

/// `smooth --steps` is validated as the server validates `steps` (1 to 1000): 0 and values
/// past the bound are usage errors naming the rule, not a no-op or a very long run.
#[test]
fn smooth_steps_are_bounded_as_on_the_server() {
    let input = scratch_with(
        "steps_octahedron.obj",
        "v 1 0 0\nv -1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nv 0 0 -1\n\
         f 1 3 5\nf 3 2 5\nf 2 4 5\nf 4 1 5\nf 3 1 6\nf 2 3 6\nf 4 2 6\nf 1 4 6\n",
    );
    let output = scratch("steps_out.obj");
    for steps in ["0", "1001", "4294967295"] {
        let out = run_to(&["smooth", "--steps", steps], &input, &output);
        let stderr = refusal(&out, &format!("--steps {steps}"));
        assert!(
            stderr.contains("--steps: expected an integer from 1 to 1000"),
            "--steps {steps}: {stderr}"
        );
    }
    for (flag, value) in [("--time-step", "0"), ("--min-weight", "-2")] {
        let out = run_to(&["smooth", flag, value], &input, &output);
        assert!(refusal(&out, &format!("{flag} {value}")).contains(flag));
    }
    assert_success(&run_to(
        &["smooth", "--steps", "1000", "--time-step", "0.01"],
        &input,
        &output,
    ));
}

#[test]
fn curvature_plot_flags_match_the_query_and_a_reversed_range_is_accepted() {
    let obj = generate_sphere("1", "plot-sphere.obj");
    let glb_json = |args: &[&str], name: &str| -> Value {
        let out = scratch(name);
        let mut all = vec!["curvature"];
        all.extend_from_slice(args);
        assert_success(&run_to(&all, &obj, &out));
        let glb = std::fs::read(&out).unwrap();
        let len = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
        serde_json::from_slice(&glb[20..20 + len]).unwrap()
    };
    let default = glb_json(&[], "plot-default.glb");
    let legend = &default["asset"]["extras"]["beltrami_plot"];
    assert_eq!(legend["colormap"], "cool_warm");
    let range = legend["range"].as_array().unwrap();
    assert_eq!(range[0].as_f64().unwrap(), -range[1].as_f64().unwrap());
    let doc = glb_json(
        &[
            "--color-range",
            "2,-2",
            "--colormap",
            "rainbow",
            "--plot-material",
            "replace",
        ],
        "plot-reversed.glb",
    );
    let legend = &doc["asset"]["extras"]["beltrami_plot"];
    assert_eq!(
        legend["range"],
        serde_json::json!([2.0, -2.0]),
        "as the route takes it"
    );
    assert_eq!(legend["colormap"], "rainbow");
    assert_eq!(
        doc["extensionsUsed"],
        serde_json::json!(["KHR_materials_unlit"])
    );
    for (flags, message) in [
        (["--colormap", "jet"], "jet"),
        (["--plot-material", "unlit"], "unlit"),
        (
            ["--color-range", "1,x"],
            "expected two finite numbers 'lo,hi', got '1,x'",
        ),
    ] {
        let out = run_to(
            &[&["curvature"][..], &flags[..]].concat(),
            &obj,
            &scratch("bad.glb"),
        );
        assert!(refusal(&out, flags[1]).contains(message), "{flags:?}");
    }
}

/// `beltrami operators`: the format by `-o`'s extension (`.mtx`, `.npz`, `.json`), `--matrix`
/// and `--area` as the query, an unknown extension refused with exit 2.
#[test]
fn operators_write_the_format_of_the_extension() {
    let mesh = scratch_with(
        "operators_square.obj",
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n",
    );
    let json = scratch("operators_l.json");
    assert_success(&run_to(&["operators"], &mesh, &json));
    let l: Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(l["matrix"], "laplacian");
    assert_eq!(l["shape"], serde_json::json!([4, 4]));
    assert_eq!(l["values"][0], 1.0);
    let mtx = scratch("operators_m.mtx");
    let args = ["operators", "--matrix", "mass", "--area", "barycentric"];
    assert_success(&run_to(&args, &mesh, &mtx));
    let text = std::fs::read_to_string(&mtx).unwrap();
    assert!(text.starts_with("%%MatrixMarket matrix coordinate real symmetric\n"));
    assert!(
        text.contains("\n4 4 4\n") && text.contains("\n2 2 0.16666666666666666\n"),
        "{text}"
    );
    let npz = scratch("operators_l.npz");
    assert_success(&run_to(&["operators"], &mesh, &npz));
    let bytes = std::fs::read(&npz).unwrap();
    assert_eq!(&bytes[..2], b"PK", "a zip archive");
    let out = run_to(&["operators"], &mesh, &scratch("operators.txt"));
    assert!(refusal(&out, ".txt").contains("supported: .mtx, .npz, .json"));
}

/// `smooth --estimator` classifies with the named estimator, as the library does with
/// `WeightParams::estimator`; an unknown name is a usage error (exit 2) naming the flag.
#[test]
fn smooth_estimator_flag_matches_the_library() {
    use beltrami::engine::estimators::Estimator;
    use beltrami::engine::smoothing::{SmoothMethod, SmoothParams, WeightParams};
    use beltrami::formats::MeshFormat;
    let (noisy, input) = noisy_cube_obj("noisy_cube_for_estimators.obj");
    for (name, estimator) in [
        ("rusinkiewicz", Estimator::Rusinkiewicz),
        ("jet", Estimator::Jet),
        ("icc", Estimator::Icc),
    ] {
        let output = scratch(&format!("smoothed_cube_{name}.obj"));
        let args = [
            "smooth",
            "--method",
            "anisotropic",
            "--steps",
            "2",
            "--estimator",
            name,
        ];
        let params = SmoothParams {
            method: SmoothMethod::Anisotropic,
            steps: 2,
            weights: WeightParams {
                estimator,
                ..Default::default()
            },
            ..Default::default()
        };
        let (written, expected) =
            smooth_by_cli_and_library(&args, (&noisy, &input), (&output, MeshFormat::Obj), &params);
        // OBJ writes the shortest text that reads back to the same f64.
        assert_eq!(written.positions, expected.positions, "{name}");
    }
    let out = run_to(
        &[
            "smooth",
            "--method",
            "anisotropic",
            "--estimator",
            "quadric",
        ],
        &input,
        &scratch("smoothed_cube_quadric.obj"),
    );
    assert!(refusal(&out, "--estimator quadric").contains("--estimator"));
}
