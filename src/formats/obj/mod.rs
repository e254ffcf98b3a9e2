//! Wavefront OBJ: [`read`] (positions and faces; n-gons fan-triangulated, negative indices,
//! position indices only), [`write`] (a mesh) and [`rewrite`] (an input OBJ with new
//! positions, every other record kept).

pub mod read;
pub mod rewrite;
pub mod write;

pub use read::{ObjError, ObjLimits, ObjMesh, read_obj};
pub use rewrite::rewrite_obj_positions;
pub use write::*;

use crate::formats::read::{Location, MeshFormat, ReadError, ReadErrorKind, ReadLimits, ReadMesh};

impl From<read::ObjError> for ReadError {
    fn from(e: read::ObjError) -> Self {
        use read::ObjError as E;
        let message = e.to_string();
        let (kind, line) = match e {
            E::Syntax { line, .. } => (ReadErrorKind::Syntax, Some(line)),
            E::IndexOutOfRange { line, .. } => (ReadErrorKind::IndexOutOfRange, Some(line)),
            E::NonFiniteCoordinate { line, .. } => (ReadErrorKind::NonFinite, Some(line)),
            E::RepeatedVertex { line, .. } => (ReadErrorKind::RepeatedVertex, Some(line)),
            E::TooLarge { limit, .. } => (ReadErrorKind::TooLarge { limit }, None),
            E::NoVertices | E::NoFaces => (ReadErrorKind::Empty, None),
        };
        // ObjError's own message already starts with "line N: "; keep only the rest.
        let message = match line {
            Some(l) => message
                .strip_prefix(&format!("line {l}: "))
                .unwrap_or(&message)
                .to_string(),
            None => message,
        };
        ReadError {
            format: MeshFormat::Obj,
            kind,
            location: line.map(Location::Line),
            message,
        }
    }
}

/// Reads an OBJ file into a [`ReadMesh`].
pub fn read_obj_mesh(bytes: &[u8], limits: &ReadLimits) -> Result<ReadMesh, ReadError> {
    let obj = read::read_obj(
        bytes,
        &read::ObjLimits {
            max_vertices: limits.max_vertices,
            max_triangles: limits.max_triangles,
        },
    )?;
    Ok(ReadMesh {
        positions: obj.positions,
        triangles: obj.triangles,
    })
}
