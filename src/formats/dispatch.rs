//! The one entry to every mesh format: [`read_mesh`] and [`read_document`] take bytes in any
//! [`MeshFormat`], [`write_mesh`] writes one. The readers and writers themselves live in the
//! format's own module ([`obj`], [`ply`], [`stl`], [`off`], [`json`], [`gltf`]).

use std::io::Write;

use crate::formats::gltf::GltfMeshes;
use crate::formats::json::JsonComplex;
use crate::formats::read::{MeshFormat, ReadError, ReadLimits, ReadMesh};
use crate::formats::write::MeshWriteError;
use crate::formats::{gltf, json, obj, off, ply, stl};

/// A mesh upload as its format holds it.
#[derive(Debug)]
pub enum MeshDocument {
    /// One triangle mesh in R^3: OBJ, PLY, STL, OFF, or a JSON mesh with rows of 3.
    Mesh(ReadMesh),
    /// The triangle meshes of a glTF document (GLB, or `.gltf` with its resources).
    Gltf(GltfMeshes),
    /// A JSON mesh in R^n (n != 3) or of tetrahedra: the nD engine's.
    Complex(JsonComplex),
}

/// Reads `bytes` as `format`, keeping what the format holds: a glTF's meshes one by one (its
/// buffers and images found by `resources`, which maps a `uri` to the uploaded bytes), a JSON
/// complex as it is.
///
/// # Errors
/// The format reader's [`ReadError`], located (line, byte offset or element).
pub fn read_document(
    bytes: &[u8],
    format: MeshFormat,
    resources: &dyn Fn(&str) -> Option<Vec<u8>>,
    limits: &ReadLimits,
) -> Result<MeshDocument, ReadError> {
    match format {
        MeshFormat::Glb | MeshFormat::Gltf => {
            gltf::read_gltf(bytes, resources, limits).map(MeshDocument::Gltf)
        }
        MeshFormat::Json => Ok(json::read_json_complex(bytes, limits)?
            .into_surface_mesh()
            .map_or_else(MeshDocument::Complex, MeshDocument::Mesh)),
        MeshFormat::Obj => obj::read_obj_mesh(bytes, limits).map(MeshDocument::Mesh),
        MeshFormat::Ply => ply::read_ply(bytes, limits).map(MeshDocument::Mesh),
        MeshFormat::Stl => stl::read_stl(bytes, limits).map(MeshDocument::Mesh),
        MeshFormat::Off => off::read_off(bytes, limits).map(MeshDocument::Mesh),
    }
}

/// Reads `bytes` as `format` into one triangle mesh in R^3, whatever the format: a glTF's
/// meshes (buffers embedded or as `data:` URIs) are concatenated in document order, the order
/// of the JSON result's vertices; a JSON complex that is not a surface in R^3 is
/// [`crate::formats::ReadErrorKind::Unsupported`].
///
/// # Errors
/// The format reader's [`ReadError`].
pub fn read_mesh(
    bytes: &[u8],
    format: MeshFormat,
    limits: &ReadLimits,
) -> Result<ReadMesh, ReadError> {
    match format {
        MeshFormat::Json => json::read_json_mesh(bytes, limits),
        _ => match read_document(bytes, format, &|_| None, limits)? {
            MeshDocument::Mesh(mesh) => Ok(mesh),
            MeshDocument::Gltf(gltf) => Ok(concatenate(gltf)),
            MeshDocument::Complex(_) => unreachable!("only a JSON mesh holds a complex"),
        },
    }
}

/// The meshes of a glTF document as one mesh, in document order.
fn concatenate(gltf: GltfMeshes) -> ReadMesh {
    let mut out = ReadMesh::default();
    for m in gltf.meshes {
        let first = out.positions.len() as u32;
        out.positions.extend_from_slice(&m.mesh.positions);
        out.triangles
            .extend(m.mesh.triangles.iter().map(|t| t.map(|i| i + first)));
    }
    out
}

/// Writes `positions` and `triangles` in `format`: OBJ, PLY (binary little endian), binary
/// STL, OFF, JSON mesh, or GLB ([`gltf::mesh_glb`]). `Gltf` is [`MeshWriteError::Unsupported`] (a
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
        MeshFormat::Obj => obj::write_obj_mesh(w, positions, triangles),
        MeshFormat::Ply => ply::write_ply(
            w,
            positions,
            triangles,
            ply::PlyEncoding::BinaryLittleEndian,
        ),
        MeshFormat::Stl => stl::write_stl(w, positions, triangles),
        MeshFormat::Off => off::write_off(w, positions, triangles),
        MeshFormat::Json => json::write_json_mesh(w, positions, triangles),
        MeshFormat::Glb => {
            let glb = gltf::mesh_glb(positions, triangles)?;
            w.write_all(&glb)?;
            w.flush()?;
            Ok(())
        }
        MeshFormat::Gltf => Err(MeshWriteError::Unsupported(format)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::ReadErrorKind;
    use crate::formats::gltf::mesh_glb;
    use crate::formats::sniff;
    use crate::formats::test_support::binary_stl;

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
        read_mesh(bytes, format, &ReadLimits::default())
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
            crate::formats::gltf::read_gltf(&glb, &|_| None, &ReadLimits::default()).unwrap();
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
        ::gltf::Gltf::from_slice(&glb).unwrap();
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
        // Every format but glTF JSON, which is not written (its error is tested below).
        for format in MeshFormat::ALL
            .into_iter()
            .filter(|f| *f != MeshFormat::Gltf)
        {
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

    #[test]
    fn read_mesh_dispatches() {
        let limits = ReadLimits::default();
        let obj = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
        let off = b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
        let ply = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
            property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\
            0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
        let stl = b"solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n\
            vertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
        let binary = binary_stl(b"solid", 1);
        for bytes in [&obj[..], off, ply, stl, &binary] {
            let format = sniff::sniff(bytes).unwrap();
            let mesh = read_mesh(bytes, format, &limits).unwrap();
            assert_eq!(mesh.triangles, vec![[0, 1, 2]], "{format:?}");
            assert_eq!(mesh.positions.len(), 3, "{format:?}");
        }
        // JSON and glTF go through their own readers (no longer `Unsupported` here).
        let json = br#"{"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "faces": [[0, 1, 2]]}"#;
        let mesh = read_mesh(json, MeshFormat::Json, &limits).unwrap();
        assert_eq!(mesh.triangles, vec![[0, 1, 2]]);
        for format in [MeshFormat::Json, MeshFormat::Glb, MeshFormat::Gltf] {
            let e = read_mesh(b"{}", format, &limits).unwrap_err();
            assert_ne!(e.kind, ReadErrorKind::Unsupported, "{format:?}");
            // The glTF reader names the container it found (`{}` is a .gltf document).
            let gltf = matches!(e.format, MeshFormat::Glb | MeshFormat::Gltf);
            assert!(
                e.format == format || gltf && format != MeshFormat::Json,
                "{e}"
            );
        }
        // Errors keep the reader's format.
        let e = read_mesh(b"OFF\n", MeshFormat::Off, &limits).unwrap_err();
        assert_eq!(e.format, MeshFormat::Off);
    }
}
