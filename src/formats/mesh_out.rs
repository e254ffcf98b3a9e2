//! Writing a mesh back in the client's own format: the output side of smoothing, where the
//! result is the input mesh with new positions.
//!
//! [`write_mesh`] dispatches on the input's [`MeshFormat`] to the writers of OBJ
//! ([`super::obj`]), PLY ([`super::ply`]), binary STL ([`super::stl`]), OFF ([`super::off`]),
//! the JSON mesh ([`super::json_mesh`]) and a minimal GLB ([`mesh_glb`]); a glTF input is
//! rewritten in place instead ([`super::gltf_positions::rewrite_gltf_positions`]).
//!
//! Common rules of every writer:
//! - vertices in the given order, faces in the given order, each triangle's corners in its
//!   order (so the winding and the client's vertex order survive); for STL, a triangle soup,
//!   facet `i` is triangle `i` with its corners in order;
//! - text formats write coordinates in shortest round-trip form (`ryu`): the repository's
//!   readers give back the same `f64` bit for bit. PLY is written with `double` properties
//!   (exact as well); binary STL holds `f32`, so its coordinates come back rounded to `f32`;
//! - nothing is written unless the whole mesh can be: every coordinate must be finite (and, for
//!   STL and GLB, within the `f32` range), every index must name a vertex; otherwise a
//!   [`MeshWriteError`] names the first culprit. No writer ever emits NaN or infinity.

use std::fmt;
use std::io::{self, Write};

use crate::engine::io::{MeshFormat, ReadError};

/// Why a mesh could not be written.
#[derive(Debug)]
pub enum MeshWriteError {
    /// A coordinate that the format cannot hold: not finite, or (for `f32` formats) outside the
    /// `f32` range. `mesh` is the glTF mesh entry (index into `GltfMeshes::meshes`) when there
    /// are several meshes.
    BadCoordinate {
        mesh: Option<usize>,
        vertex: usize,
        value: f64,
        why: &'static str,
    },
    /// A triangle refers to a vertex that does not exist.
    IndexOutOfRange {
        face: usize,
        index: u32,
        vertex_count: usize,
    },
    /// The output exceeds what the format can describe (a binary STL's `u32` facet count, a
    /// GLB's 4 GiB).
    TooLarge(String),
    /// The format has no writer here (a `.gltf` JSON output: ask for GLB).
    Unsupported(MeshFormat),
    /// The glTF document the output is built from could not be read.
    Document(ReadError),
    /// The sink failed.
    Io(io::Error),
}

impl fmt::Display for MeshWriteError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MeshWriteError::BadCoordinate {
                mesh,
                vertex,
                value,
                why,
            } => {
                if let Some(m) = mesh {
                    write!(f, "mesh {m} ")?;
                }
                write!(
                    f,
                    "vertex {vertex}: coordinate {value} cannot be written ({why})"
                )
            }
            MeshWriteError::IndexOutOfRange {
                face,
                index,
                vertex_count,
            } => write!(
                f,
                "face {face}: index {index} is out of range (the mesh has {vertex_count} vertices)"
            ),
            MeshWriteError::TooLarge(what) => write!(f, "the output is too large: {what}"),
            MeshWriteError::Unsupported(format) => write!(
                f,
                "no {} writer: a glTF result is written as GLB",
                format.name()
            ),
            MeshWriteError::Document(e) => write!(f, "{e}"),
            MeshWriteError::Io(e) => write!(f, "writing the mesh: {e}"),
        }
    }
}

impl std::error::Error for MeshWriteError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            MeshWriteError::Document(e) => Some(e),
            MeshWriteError::Io(e) => Some(e),
            _ => None,
        }
    }
}

impl From<io::Error> for MeshWriteError {
    fn from(e: io::Error) -> Self {
        MeshWriteError::Io(e)
    }
}

impl From<ReadError> for MeshWriteError {
    fn from(e: ReadError) -> Self {
        MeshWriteError::Document(e)
    }
}

/// What range a format's coordinates have.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Precision {
    F64,
    F32,
}

/// Checks every coordinate (finite; within the `f32` range for [`Precision::F32`]) and every
/// index; the first culprit is the error.
pub(crate) fn check_mesh<const N: usize>(
    positions: &[[f64; N]],
    triangles: &[[u32; 3]],
    precision: Precision,
    mesh: Option<usize>,
) -> Result<(), MeshWriteError> {
    for (vertex, p) in positions.iter().enumerate() {
        for &value in p {
            let why = if !value.is_finite() {
                "not finite"
            } else if precision == Precision::F32 && !(value as f32).is_finite() {
                "outside the f32 range of the format"
            } else {
                continue;
            };
            return Err(MeshWriteError::BadCoordinate {
                mesh,
                vertex,
                value,
                why,
            });
        }
    }
    let vertex_count = positions.len();
    for (face, t) in triangles.iter().enumerate() {
        if let Some(&index) = t.iter().find(|&&v| v as usize >= vertex_count) {
            return Err(MeshWriteError::IndexOutOfRange {
                face,
                index,
                vertex_count,
            });
        }
    }
    Ok(())
}

/// Appends `x` (finite) in shortest round-trip form.
#[inline]
pub(crate) fn push_f64(out: &mut Vec<u8>, buffer: &mut ryu::Buffer, x: f64) {
    out.extend_from_slice(buffer.format_finite(x).as_bytes());
}

/// Appends `v` in decimal.
#[inline]
pub(crate) fn push_u64(out: &mut Vec<u8>, mut v: u64) {
    let mut digits = [0u8; 20];
    let mut i = digits.len();
    loop {
        i -= 1;
        digits[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    out.extend_from_slice(&digits[i..]);
}

/// Bytes gathered before each `write_all`.
pub(crate) const FLUSH_AT: usize = 1 << 16;

/// Writes `positions` and `triangles` in `format`: OBJ, PLY (binary little endian), binary
/// STL, OFF, JSON mesh, or GLB ([`mesh_glb`]). `Gltf` is [`MeshWriteError::Unsupported`] (a
/// glTF input's result is its own document rewritten, as GLB).
///
/// # Errors
/// A coordinate or index the format cannot hold (nothing is written then), a facet count
/// beyond `u32` (STL), or the sink's error.
pub fn write_mesh<W: Write>(
    w: &mut W,
    format: MeshFormat,
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
) -> Result<(), MeshWriteError> {
    match format {
        MeshFormat::Obj => super::obj::write_obj_mesh(w, positions, triangles),
        MeshFormat::Ply => super::ply::write_ply(
            w,
            positions,
            triangles,
            super::ply::PlyEncoding::BinaryLittleEndian,
        ),
        MeshFormat::Stl => super::stl::write_stl(w, positions, triangles),
        MeshFormat::Off => super::off::write_off(w, positions, triangles),
        MeshFormat::Json => super::json_mesh::write_json_mesh(w, positions, triangles),
        MeshFormat::Glb => {
            let glb = mesh_glb(positions, triangles)?;
            w.write_all(&glb)?;
            w.flush()?;
            Ok(())
        }
        MeshFormat::Gltf => Err(MeshWriteError::Unsupported(format)),
    }
}

/// A minimal GLB of a mesh that did not come as glTF ([`super::gltf::mesh_to_glb`]: one
/// scene, node, mesh and triangle primitive, POSITION with min/max, u32 indices) with unit
/// NORMALs computed on the welded geometry
/// ([`super::gltf_positions::welded_vertex_normals`]), so that copies of a vertex (an STL
/// soup's corners, an OBJ's seams) shade as one smooth surface.
///
/// # Errors
/// A coordinate that is not finite or outside the `f32` range, an index out of range, or a
/// mesh beyond the 4 GiB of a GLB file.
pub fn mesh_glb(positions: &[[f64; 3]], triangles: &[[u32; 3]]) -> Result<Vec<u8>, MeshWriteError> {
    check_mesh(positions, triangles, Precision::F32, None)?;
    // 12 bytes per position, 12 per normal, 12 per triangle, and the JSON.
    let estimate = 24 * positions.len() as u64 + 12 * triangles.len() as u64 + 4096;
    if estimate > u32::MAX as u64 {
        return Err(MeshWriteError::TooLarge(
            "a GLB file holds at most 4 GiB".into(),
        ));
    }
    let normals: Vec<[f32; 3]> = super::gltf_positions::welded_vertex_normals(positions, triangles)
        .iter()
        .map(|n| n.map(|c| c as f32))
        .collect();
    Ok(super::gltf::mesh_to_glb(
        positions,
        triangles,
        &[],
        None,
        Some(&normals),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::io::{ReadLimits, ReadMesh, sniff};
    use crate::formats::json_mesh::read_json_mesh;

    /// Coordinates that stress the shortest round-trip form.
    pub(crate) fn tricky_mesh() -> ReadMesh {
        ReadMesh {
            positions: vec![
                [0.0, -0.0, 1.0],
                [0.1, 1.0 / 3.0, std::f64::consts::PI],
                [1e-300, 5e-324, -1e300],
                [123_456_789.123_456_79, -2.5e-7, 7.0],
                [f64::MAX, f64::MIN_POSITIVE, -1.0],
                [0.3, 0.2, 0.1], // referenced by no face: kept in place
            ],
            triangles: vec![[0, 1, 2], [1, 3, 2], [0, 4, 3]],
        }
    }

    /// A mesh whose coordinates are exact in f32 (for STL and GLB).
    pub(crate) fn f32_mesh() -> ReadMesh {
        ReadMesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.5, 1.0, -0.25],
                [0.1f32 as f64, 3.0e-5f32 as f64, 1.0e30f32 as f64],
            ],
            triangles: vec![[0, 1, 2], [2, 1, 3], [3, 0, 2]],
        }
    }

    fn read_back(format: MeshFormat, bytes: &[u8]) -> ReadMesh {
        match format {
            MeshFormat::Json => read_json_mesh(bytes, &ReadLimits::default()),
            _ => sniff::read_mesh(bytes, format, &ReadLimits::default()),
        }
        .unwrap_or_else(|e| panic!("{format:?}: {e}"))
    }

    #[test]
    fn every_text_format_round_trips_bit_for_bit() {
        let mesh = tricky_mesh();
        for format in [
            MeshFormat::Obj,
            MeshFormat::Ply,
            MeshFormat::Off,
            MeshFormat::Json,
        ] {
            let mut out = Vec::new();
            write_mesh(&mut out, format, &mesh.positions, &mesh.triangles).unwrap();
            assert_eq!(sniff::sniff(&out), Some(format), "{format:?} is recognised");
            let back = read_back(format, &out);
            assert_eq!(back.triangles, mesh.triangles, "{format:?}");
            assert_eq!(back.positions.len(), mesh.positions.len(), "{format:?}");
            for (a, b) in back.positions.iter().zip(&mesh.positions) {
                // Bit for bit, -0.0 included.
                assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "{format:?}");
            }
        }
    }

    #[test]
    fn stl_and_glb_round_trip_in_f32() {
        let mesh = f32_mesh();
        let mut stl = Vec::new();
        write_mesh(&mut stl, MeshFormat::Stl, &mesh.positions, &mesh.triangles).unwrap();
        assert_eq!(sniff::sniff(&stl), Some(MeshFormat::Stl));
        let back = read_back(MeshFormat::Stl, &stl);
        let soup: Vec<[f64; 3]> = mesh
            .triangles
            .iter()
            .flat_map(|t| t.map(|v| mesh.positions[v as usize]))
            .collect();
        assert_eq!(back.positions, soup, "facet corners in triangle order");
        let n = mesh.triangles.len() as u32;
        assert_eq!(
            back.triangles,
            (0..n)
                .map(|i| [3 * i, 3 * i + 1, 3 * i + 2])
                .collect::<Vec<_>>()
        );

        let glb = mesh_glb(&mesh.positions, &mesh.triangles).unwrap();
        let read =
            crate::engine::io::gltf::read_gltf(&glb, &|_| None, &ReadLimits::default()).unwrap();
        assert_eq!(read.meshes[0].mesh, mesh);
        let mut via_dispatch = Vec::new();
        write_mesh(
            &mut via_dispatch,
            MeshFormat::Glb,
            &mesh.positions,
            &mesh.triangles,
        )
        .unwrap();
        assert_eq!(via_dispatch, glb);
        gltf::Gltf::from_slice(&glb).unwrap();
    }

    #[test]
    fn an_stl_input_comes_back_as_the_same_soup() {
        // An STL read, written back with its own positions, reads as the same mesh.
        let mesh = f32_mesh();
        let mut stl = Vec::new();
        write_mesh(&mut stl, MeshFormat::Stl, &mesh.positions, &mesh.triangles).unwrap();
        let soup = read_back(MeshFormat::Stl, &stl);
        let mut again = Vec::new();
        write_mesh(
            &mut again,
            MeshFormat::Stl,
            &soup.positions,
            &soup.triangles,
        )
        .unwrap();
        assert_eq!(again, stl);
        assert_eq!(read_back(MeshFormat::Stl, &again), soup);
    }

    #[test]
    fn nothing_is_written_for_a_bad_coordinate_or_index() {
        let mut mesh = f32_mesh();
        mesh.positions[3][1] = f64::NAN;
        for format in [
            MeshFormat::Obj,
            MeshFormat::Ply,
            MeshFormat::Stl,
            MeshFormat::Off,
            MeshFormat::Json,
            MeshFormat::Glb,
        ] {
            let mut out = Vec::new();
            let e = write_mesh(&mut out, format, &mesh.positions, &mesh.triangles).unwrap_err();
            assert!(
                matches!(e, MeshWriteError::BadCoordinate { vertex: 3, .. }),
                "{format:?}: {e}"
            );
            assert!(out.is_empty(), "{format:?} wrote {} bytes", out.len());
        }
        let big = [[0.0, 0.0, 0.0], [1e39, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let e = write_mesh(&mut Vec::new(), MeshFormat::Stl, &big, &[[0, 1, 2]]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "vertex 1: coordinate 1000000000000000000000000000000000000000 cannot be written \
             (outside the f32 range of the format)"
        );
        // f64 formats take it.
        write_mesh(&mut Vec::new(), MeshFormat::Ply, &big, &[[0, 1, 2]]).unwrap();
        let e = write_mesh(&mut Vec::new(), MeshFormat::Off, &big, &[[0, 1, 3]]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "face 0: index 3 is out of range (the mesh has 3 vertices)"
        );
        let e = write_mesh(&mut Vec::new(), MeshFormat::Gltf, &big, &[]).unwrap_err();
        assert!(matches!(e, MeshWriteError::Unsupported(MeshFormat::Gltf)));
    }

    #[test]
    fn shared_meshes_round_trip_in_their_own_format() {
        // Real files, when the shared data folder is there: read, write in the same format,
        // read again: the same mesh.
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/meshes");
        let files = [
            ("common-3d-test-models/fandisk.obj", MeshFormat::Obj),
            ("libigl-tutorial-data/camelhead.off", MeshFormat::Off),
            ("libigl-tutorial-data/halftunnel.off", MeshFormat::Off),
        ];
        let mut checked = 0;
        for (file, format) in files {
            let Ok(bytes) = std::fs::read(root.join(file)) else {
                continue;
            };
            let mesh = read_back(format, &bytes);
            let mut out = Vec::new();
            write_mesh(&mut out, format, &mesh.positions, &mesh.triangles).unwrap();
            assert_eq!(read_back(format, &out), mesh, "{file}");
            checked += 1;
        }
        if checked == 0 {
            eprintln!("no shared meshes; skipped");
        }
    }
}
