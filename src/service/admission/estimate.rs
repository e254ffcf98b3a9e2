//! The peak memory of a job, estimated from its body's size and format before anything is
//! parsed, and for fields from the sample count their header declares.
//!
//! Measured with `/usr/bin/time -v` (maximum resident set size, less the 6.9 MB of an idle
//! process) on the CLI, which reads the file whole and runs the same pipeline as a job (its
//! `.npz` or mesh output included), on octahedron spheres of 65,538 and 262,146 vertices
//! (`beltrami generate sphere --levels 7|8`, converted by `beltrami smooth --steps 1 -o`),
//! 2026-12-23, release build. Peak bytes per body byte, the larger of the two sizes:
//!
//! | job | OBJ | PLY (binary) | STL (binary) | GLB | JSON mesh |
//! |---|---:|---:|---:|---:|---:|
//! | curvature | 7.3 | 13.5 | 17.5 | 14.1 | 7.1 |
//! | smooth, implicit (direct solver, also forced at 262k) | 14.6 | 30.0 | 15.9 | 29.7 | 14.1 |
//! | smooth, anisotropic (65k) | | 100.4 | | | |
//!
//! A curvature job with a neighbourhood estimator (`?estimator=`) holds the estimator's arrays
//! beside the paper pass's results (per-face measures or tensors, per-vertex outcomes): by the
//! same measure on the same files, 2026-12-24, the estimators at their default radii (the
//! radius changes only per-thread scratch), the larger of the two sizes:
//!
//! | curvature, estimator | OBJ | PLY (binary) | STL (binary) | GLB | JSON mesh | peak bytes per vertex beyond `meyer` |
//! |---|---:|---:|---:|---:|---:|---:|
//! | meyer (remeasured) | 7.7 | 14.6 | 18.2 | 15.3 | 7.6 | |
//! | jet | 7.9 | 15.0 | 18.3 | 15.6 | 7.7 | 9 to 64 |
//! | icc | 9.2 | 17.5 | 18.3 | 18.2 | 8.9 | 12 to 150 |
//! | rusinkiewicz | 9.3 | 17.6 | 19.4 | 18.5 | 9.1 | 1 to 250 |
//!
//! (the last column's largest figures include the 1,048,578-vertex sphere as OBJ, 112 MB:
//! `meyer` 637 MiB, `jet` 646, `icc` 784, `rusinkiewicz` 886, that is 5.9, 6.0, 7.3 and 8.2
//! per body byte). An STL's peak is its welding, before the estimator runs, so it grows least.
//! The anisotropic smoother's classification with an estimator peaked within 1 % of its
//! `meyer` classification's (65k PLY: 334 to 337 MB, 102 to 103 per body byte, under the 105
//! below), so smoothing has no estimator term.
//!
//! The table's files hold 100 (OBJ, STL, JSON) or 48 to 50 (PLY, GLB) bytes per vertex; the
//! constants below round each ratio up and multiply it by [`SAFETY`] for denser files (shorter
//! coordinates). Anisotropic smoothing's other formats are scaled from PLY by their bytes per
//! vertex. Fields: a Beltrami flow on a grey PNG peaked at 339 (1024 x 1024) and 367 (2048 x
//! 2048) bytes per pixel; [`FIELD_BYTES_PER_VALUE`] per sample and channel, twice that per
//! `.npy` value (a volume's voxels have more neighbours).

use crate::engine::estimators::Estimator;
use crate::engine::smoothing::SmoothMethod;
use crate::formats::MeshFormat;
use crate::pipeline::Task;
use crate::pipeline::field::FieldFormat;

/// Margin on the measured ratios, for files denser than the measured ones.
pub const SAFETY: f64 = 1.5;

/// Peak bytes of a field job per sample and channel of a PNG.
pub const FIELD_BYTES_PER_VALUE: u64 = 400;

/// Measured peak bytes per body byte of a mesh job (the module's table, rounded up), before
/// [`SAFETY`].
fn measured_ratio(task: &Task, format: MeshFormat) -> f64 {
    use MeshFormat::*;
    let anisotropic =
        matches!(task, Task::Smooth(p) if p.smooth.method == SmoothMethod::Anisotropic);
    let smooth = matches!(task, Task::Smooth(_));
    if let Task::Curvature(p) = task {
        return curvature_ratio(p.estimator.estimator, format);
    }
    match (smooth, anisotropic, format) {
        (false, _, f) => curvature_ratio(Estimator::Meyer, f),
        (true, false, Obj | Off | Json) => 15.0,
        (true, false, Ply | Glb | Gltf) => 30.0,
        (true, false, Stl) => 16.0,
        // Anisotropic: 100.4 per PLY byte at 50 bytes per vertex, about 5 kB per vertex.
        (true, true, Obj | Off | Json | Stl) => 52.0,
        (true, true, Ply | Glb | Gltf) => 105.0,
    }
}

/// Measured peak bytes per body byte of a curvature job by its estimator (the module's
/// tables, rounded up), before [`SAFETY`]; `meyer`'s are the first table's.
fn curvature_ratio(estimator: Estimator, format: MeshFormat) -> f64 {
    use MeshFormat::*;
    match (estimator, format) {
        (Estimator::Meyer, Obj | Off | Json) => 7.5,
        (Estimator::Meyer, Ply) => 14.0,
        (Estimator::Meyer, Stl) => 18.0,
        (Estimator::Meyer, Glb | Gltf) => 14.5,
        (Estimator::Jet, Obj | Off | Json) => 8.0,
        (Estimator::Jet, Ply) => 15.0,
        (Estimator::Jet, Stl) => 18.5,
        (Estimator::Jet, Glb | Gltf) => 16.0,
        (Estimator::Icc | Estimator::Rusinkiewicz, Obj | Off | Json) => 9.5,
        (Estimator::Icc | Estimator::Rusinkiewicz, Ply) => 18.0,
        (Estimator::Icc, Stl) => 18.5,
        (Estimator::Rusinkiewicz, Stl) => 19.5,
        (Estimator::Icc | Estimator::Rusinkiewicz, Glb | Gltf) => 19.0,
    }
}

/// The estimated peak bytes of a job on a body of `body_bytes` (the body included): a mesh
/// job by its format (`None`: the largest of any format), a field job by its body alone
/// (raised by [`field_peak_bytes`] once its header is read).
pub fn peak_bytes(task: &Task, format: Option<MeshFormat>, body_bytes: u64) -> u64 {
    let ratio = match task {
        Task::FieldCurvature(_) | Task::FieldSmooth(_) => return body_bytes,
        _ => match format {
            Some(f) => measured_ratio(task, f),
            None => MeshFormat::ALL
                .iter()
                .map(|&f| measured_ratio(task, f))
                .fold(0.0, f64::max),
        },
    };
    (body_bytes as f64 * ratio * SAFETY).ceil() as u64
}

/// The estimated peak of a field job once its body is read: a PNG or `.npy` from the values its
/// header declares (at most `max_values`: beyond it the job's reader refuses the field with
/// the 413 that names the field limit), a JSON complex like a JSON mesh being smoothed (per
/// byte). `None` when the header cannot be read (the job's reader then refuses the body).
pub fn field_peak_bytes(format: FieldFormat, body: &[u8], max_values: u64) -> Option<u64> {
    let body_bytes = body.len() as u64;
    let values = match format {
        FieldFormat::Png => png_values(body)?
            .min(max_values)
            .saturating_mul(FIELD_BYTES_PER_VALUE),
        FieldFormat::Npy => npy_values(body)?
            .min(max_values)
            .saturating_mul(2 * FIELD_BYTES_PER_VALUE),
        FieldFormat::Json => (body_bytes as f64 * 15.0 * SAFETY).ceil() as u64,
    };
    Some(body_bytes.saturating_add(values))
}

/// Width x height x channels of a PNG, from its `IHDR` (bytes 16 to 25).
fn png_values(body: &[u8]) -> Option<u64> {
    let ihdr = body.get(16..26)?;
    let width = u32::from_be_bytes(ihdr[0..4].try_into().ok()?) as u64;
    let height = u32::from_be_bytes(ihdr[4..8].try_into().ok()?) as u64;
    let channels = match ihdr[9] {
        0 | 3 => 1, // grey, palette
        4 => 2,     // grey + alpha
        2 => 3,     // RGB
        6 => 4,     // RGBA
        _ => return None,
    };
    Some(width.saturating_mul(height).saturating_mul(channels))
}

/// The product of a `.npy` array's `shape`, from its header dictionary.
fn npy_values(body: &[u8]) -> Option<u64> {
    if body.get(..6)? != b"\x93NUMPY" {
        return None;
    }
    let (length, start) = match body.get(6)? {
        1 => (
            u16::from_le_bytes(body.get(8..10)?.try_into().ok()?) as usize,
            10,
        ),
        _ => (
            u32::from_le_bytes(body.get(8..12)?.try_into().ok()?) as usize,
            12,
        ),
    };
    let header = std::str::from_utf8(body.get(start..start + length)?).ok()?;
    let shape = header.split_once("'shape'")?.1;
    let inside = shape.split_once('(')?.1.split_once(')')?.0;
    inside
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .try_fold(1u64, |product, d| {
            Some(product.saturating_mul(d.parse().ok()?))
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn field_headers_give_their_values() {
        let mut png = b"\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR".to_vec();
        png.extend(2048u32.to_be_bytes());
        png.extend(1024u32.to_be_bytes());
        png.extend([8, 2, 0, 0, 0]);
        assert_eq!(png_values(&png), Some(2048 * 1024 * 3));
        let dict = "{'descr': '<f8', 'fortran_order': False, 'shape': (64, 32, 3), }";
        let mut npy = b"\x93NUMPY\x01\x00".to_vec();
        npy.extend((dict.len() as u16).to_le_bytes());
        npy.extend(dict.as_bytes());
        assert_eq!(npy_values(&npy), Some(64 * 32 * 3));
        assert_eq!(npy_values(b"\x93NUMPY"), None);
        assert_eq!(png_values(b"short"), None);
    }

    #[test]
    fn a_neighbourhood_estimator_raises_a_curvature_jobs_estimate() {
        use crate::engine::estimators::EstimatorParams;
        use crate::pipeline::params::CurvatureJobParams;
        let task = |estimator| {
            Task::Curvature(CurvatureJobParams {
                estimator: EstimatorParams {
                    estimator,
                    ..Default::default()
                },
                ..Default::default()
            })
        };
        for f in MeshFormat::ALL {
            let meyer = peak_bytes(&task(Estimator::Meyer), Some(f), 1000);
            let rusinkiewicz = peak_bytes(&task(Estimator::Rusinkiewicz), Some(f), 1000);
            for estimator in [Estimator::Jet, Estimator::Icc] {
                let estimated = peak_bytes(&task(estimator), Some(f), 1000);
                assert!(
                    meyer < estimated && estimated <= rusinkiewicz,
                    "{f:?} {estimator}"
                );
            }
        }
        // The 1,048,578-vertex sphere's OBJ (112,144,111 bytes): rusinkiewicz peaked at 886 MiB.
        let sphere = 112_144_111;
        let rusinkiewicz = peak_bytes(
            &task(Estimator::Rusinkiewicz),
            Some(MeshFormat::Obj),
            sphere,
        );
        assert!(rusinkiewicz > 886 << 20, "{rusinkiewicz}");
        // The default is the paper's operator, estimated as before.
        assert_eq!(
            peak_bytes(&task(Estimator::Meyer), Some(MeshFormat::Obj), 1000),
            (1000.0 * 7.5 * SAFETY).ceil() as u64
        );
    }

    #[test]
    fn an_unknown_format_is_estimated_as_the_heaviest() {
        let task = Task::Curvature(Default::default());
        let unknown = peak_bytes(&task, None, 1000);
        for f in MeshFormat::ALL {
            assert!(peak_bytes(&task, Some(f), 1000) <= unknown, "{f:?}");
        }
        assert_eq!(unknown, (1000.0 * 18.0 * SAFETY) as u64);
    }
}
