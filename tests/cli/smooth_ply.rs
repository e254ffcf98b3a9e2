//! A smoothed PLY read by a third-party reader: python `plyfile` (tests/cli/ply_check.py)
//! checks that `beltrami smooth in.ply -o out.ply` keeps the encoding, the comments, every
//! element and property with its type, and writes the smoothed positions (issue 25).
//!
//! Needs Python 3 with `python3 -m pip install -r tests/cli/requirements.txt` (`.ci/run`
//! installs it); missing, the test fails and says so.

use std::path::{Path, PathBuf};
use std::process::Command;

use super::{assert_success, beltrami, scratch};
use crate::service::support::obj_faces;

/// The noisy sphere as a user's PLY in `encoding`: a comment, `obj_info`, a `material`
/// element before the vertices, normals (`float`), colours, a `double` confidence, a face
/// flag and an `edge` element.
fn user_ply(dir: &Path, encoding: &str) -> PathBuf {
    let sphere = dir.join("sphere.obj");
    let out = beltrami()
        .args(["generate", "sphere", "--levels", "3", "-o"])
        .arg(&sphere)
        .output()
        .unwrap();
    assert_success(&out);
    let text = std::fs::read_to_string(&sphere).unwrap();
    let vertices: Vec<Vec<f64>> = text
        .lines()
        .filter_map(|l| l.strip_prefix("v "))
        .map(|l| l.split(' ').map(|x| x.parse().unwrap()).collect())
        .collect();
    let faces = obj_faces(&text);
    let header = format!(
        "ply\nformat {encoding} 1.0\ncomment a user's scan\nobj_info scanner 7\n\
         element material 1\nproperty uchar red\nproperty list uchar float weights\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\nproperty uchar red\n\
         property uchar green\nproperty uchar blue\nproperty double confidence\n\
         element face {}\nproperty list uchar int vertex_indices\nproperty uchar flags\n\
         element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n",
        vertices.len(),
        faces.len()
    );
    let mut out = header.into_bytes();
    let big = encoding == "binary_big_endian";
    let put = |out: &mut Vec<u8>, value: f64, ty: &str| {
        if encoding == "ascii" {
            if !out.ends_with(b"\n") && !out.is_empty() {
                out.push(b' ');
            }
            out.extend_from_slice(value.to_string().as_bytes());
            return;
        }
        let bytes = match ty {
            "uchar" => vec![value as u8],
            "int" if big => (value as i32).to_be_bytes().to_vec(),
            "int" => (value as i32).to_le_bytes().to_vec(),
            "float" if big => (value as f32).to_be_bytes().to_vec(),
            "float" => (value as f32).to_le_bytes().to_vec(),
            _ if big => value.to_be_bytes().to_vec(),
            _ => value.to_le_bytes().to_vec(),
        };
        out.extend_from_slice(&bytes);
    };
    let end = |out: &mut Vec<u8>| {
        if encoding == "ascii" {
            out.push(b'\n');
        }
    };
    for (v, ty) in [
        (200.0, "uchar"),
        (2.0, "uchar"),
        (0.5, "float"),
        (0.25, "float"),
    ] {
        put(&mut out, v, ty);
    }
    end(&mut out);
    for (k, p) in vertices.iter().enumerate() {
        // Noise for the smoother to remove.
        for (axis, c) in p[..3].iter().enumerate() {
            let noisy = c * (1.0 + 0.05 * ((7 * k + axis) as f64).sin());
            put(&mut out, noisy, "float");
        }
        for _ in 0..3 {
            put(&mut out, 0.0, "float");
        }
        for c in [k % 256, 128, 255 - k % 256] {
            put(&mut out, c as f64, "uchar");
        }
        put(&mut out, 1.0 / (k + 1) as f64, "double");
        end(&mut out);
    }
    for (k, f) in faces.iter().enumerate() {
        put(&mut out, f.len() as f64, "uchar");
        for &i in f {
            put(&mut out, i.into(), "int");
        }
        put(&mut out, (k % 256) as f64, "uchar");
        end(&mut out);
    }
    put(&mut out, 0.0, "int");
    put(&mut out, 1.0, "int");
    end(&mut out);
    let path = dir.join(format!("{encoding}.ply"));
    std::fs::write(&path, out).unwrap();
    path
}

#[test]
fn plyfile_reads_a_smoothed_ply_with_everything_kept() {
    let install = "install Python 3 and `python3 -m pip install -r tests/cli/requirements.txt`";
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/cli/ply_check.py");
    let dir = scratch("smooth-ply-plyfile");
    std::fs::create_dir_all(&dir).unwrap();
    for encoding in ["ascii", "binary_little_endian", "binary_big_endian"] {
        let input = user_ply(&dir, encoding);
        let smoothed = dir.join(format!("{encoding}.smoothed.ply"));
        let json = dir.join(format!("{encoding}.smoothed.json"));
        for output in [&smoothed, &json] {
            let out = beltrami()
                .args(["smooth", "--steps", "3"])
                .arg(&input)
                .arg("-o")
                .arg(output)
                .output()
                .unwrap();
            assert_success(&out);
        }
        let out = Command::new("python3")
            .arg(&script)
            .args([&input, &smoothed, &json])
            .output()
            .unwrap_or_else(|e| panic!("python3 cannot be run ({e}): {install}"));
        assert!(
            out.status.success(),
            "{encoding}: plyfile check failed ({install}):\n{}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(String::from_utf8_lossy(&out.stdout).starts_with("ok "));
    }
}
