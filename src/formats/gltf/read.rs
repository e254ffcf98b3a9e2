//! A bounded glTF 2.0 reader (GLB or `.gltf` JSON): bytes in, one triangle mesh per glTF mesh out.
//!
//! Why per mesh: a glTF mesh used by several nodes is one surface drawn several times, so it is
//! computed once; separate meshes are separate surfaces. Node transforms are ignored: positions
//! are in the mesh's own coordinates (for `KHR_mesh_quantization` input that means the
//! dequantized accessor values, without the node's dequantization scale).
//!
//! Output conventions ([`GltfMesh`]):
//! - `mesh.positions` concatenates the POSITION accessors of the mesh's triangle primitives in
//!   primitive order, each accessor in accessor order, every element kept (also those no
//!   triangle uses). A POSITION accessor shared by several primitives of the mesh is included
//!   once, at its first use, and every [`PrimitiveRange`] using it points there.
//! - `mesh.triangles` index that concatenation. Seams between primitives are not welded here:
//!   the engine welds each mesh's vertices, so a surface split into primitives stays one surface.
//! - TRIANGLES are taken as written; TRIANGLE_STRIP and TRIANGLE_FAN are converted with the
//!   specification's winding: strip triangle `i` is `(v[i], v[i+1+i%2], v[i+2-i%2])`, fan
//!   triangle `i` is `(v[i+1], v[i+2], v[0])`. Triangles repeating an index (strip restarts,
//!   degenerate triangles) are dropped and counted in [`GltfMeshes::skipped`], as are indices
//!   after the last whole triangle.
//! - POINTS and LINE* primitives, and primitives without POSITION, are skipped and reported in
//!   [`GltfMeshes::skipped`] (`"mesh 0 primitive 1: mode LINES is not a surface; skipped"`);
//!   only if no triangle is left in the whole document is that an error (`Unsupported`, or
//!   `Empty` if nothing was skipped). Meshes left without triangles are left out of
//!   [`GltfMeshes::meshes`] (and reported); [`GltfMesh::mesh_index`] names the glTF mesh.
//!
//! Accepted input:
//! - GLB (the BIN chunk is buffer 0 when buffer 0 has no `uri`) or a `.gltf` JSON document.
//!   Buffers with `data:` URIs are decoded (base64, padding optional, or percent-encoded);
//!   every other URI is asked of `resources` (first as written, then percent-decoded) and a
//!   missing one is an error: `buffer 1 refers to 'scene.bin', which was not uploaded`. Paths
//!   are never resolved and nothing is opened. Only buffers a triangle primitive reads are
//!   loaded.
//! - The JSON is parsed without the `gltf` crate's validation, so documents that *require*
//!   `KHR_mesh_quantization` (or any extension not affecting geometry, like
//!   `KHR_texture_transform`) load. POSITION may be FLOAT, or (quantized, accepted with or
//!   without the extension declared) BYTE, UNSIGNED_BYTE, SHORT or UNSIGNED_SHORT, normalized
//!   (`max(c / 127, -1)`, `c / 255`, `max(c / 32767, -1)`, `c / 65535`) or not (plain cast);
//!   values are converted to f64 without the f32 rounding of a GPU.
//! - Indices: UNSIGNED_BYTE, UNSIGNED_SHORT or UNSIGNED_INT, or none (`0..count`).
//! - Interleaved buffer views (`byteStride`), accessors without a buffer view (zeros), and
//!   sparse accessors (substitutions applied over the base view or over zeros), for positions
//!   and indices alike.
//! - `KHR_draco_mesh_compression` and `EXT_meshopt_compression` are not decoded: a primitive
//!   compressed with them loads only from its uncompressed fallback (extension used but not
//!   required, fallback data present); otherwise the error (`Unsupported`) names the mesh, the
//!   primitive and the extension.
//!
//! Checks: every accessor's byte range against its buffer view and the view against its buffer
//! and the buffer's actual data (`Syntax`, naming the accessor); vertex and triangle counts
//! against [`ReadLimits`] *summed over the whole document*, before anything is allocated for
//! them (`TooLarge`); every used index against the POSITION count (`IndexOutOfRange`, naming
//! mesh, primitive and index); every position coordinate finite (`NonFinite`).

#[cfg(test)]
pub(crate) mod tests;

use gltf::json;
use gltf::json::accessor::ComponentType;
use gltf::json::mesh::{Mode, Semantic};
use gltf::json::validation::Checked;
use hashbrown::HashMap;
use rayon::prelude::*;

use crate::engine::mesh::MAX_ELEMENTS;
use crate::formats::gltf::accessor::{Layout, Source};
use crate::formats::gltf::container::{error, split_container};
use crate::formats::{MeshFormat, ReadError, ReadErrorKind, ReadLimits, ReadMesh};

/// The extension names of Draco mesh compression.
const DRACO_EXTENSION: &str = "KHR_draco_mesh_compression";

/// The component types of a vertex attribute read here (POSITION and the attributes asked
/// for): FLOAT, or the (normalized) integers `KHR_mesh_quantization` allows.
const VERTEX_COMPONENT_TYPES: [ComponentType; 5] = [
    ComponentType::F32,
    ComponentType::I8,
    ComponentType::U8,
    ComponentType::I16,
    ComponentType::U16,
];

/// The component types of a triangle index accessor.
const INDEX_COMPONENT_TYPES: [ComponentType; 3] =
    [ComponentType::U8, ComponentType::U16, ComponentType::U32];

/// Every glTF mesh that has triangles, and what was skipped on the way.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GltfMeshes {
    /// In glTF mesh order; meshes without triangle primitives are left out.
    pub meshes: Vec<GltfMesh>,
    /// One line per skipped primitive or mesh, or per primitive with dropped triangles
    /// (`"mesh 0 primitive 1: mode LINES is not a surface; skipped"`).
    pub skipped: Vec<String>,
}

/// The triangle primitives of one glTF mesh as one [`ReadMesh`].
#[derive(Debug, Clone, PartialEq)]
pub struct GltfMesh {
    /// Index into the document's `meshes`.
    pub mesh_index: usize,
    pub name: Option<String>,
    /// All triangle primitives concatenated (see the module docs).
    pub mesh: ReadMesh,
    /// One per triangle primitive read, in primitive order.
    pub primitives: Vec<PrimitiveRange>,
}

/// Where one primitive's vertices sit in [`GltfMesh::mesh`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PrimitiveRange {
    /// Index into the glTF mesh's `primitives`.
    pub primitive_index: usize,
    /// The primitive's POSITION element 0 is `mesh.positions[first_vertex]`.
    pub first_vertex: usize,
    /// The POSITION accessor's count.
    pub vertex_count: usize,
    /// The POSITION accessor; primitives sharing it share `first_vertex` too.
    pub position_accessor: usize,
}

fn mode_name(mode: Mode) -> &'static str {
    match mode {
        Mode::Points => "POINTS",
        Mode::Lines => "LINES",
        Mode::LineLoop => "LINE_LOOP",
        Mode::LineStrip => "LINE_STRIP",
        Mode::Triangles => "TRIANGLES",
        Mode::TriangleStrip => "TRIANGLE_STRIP",
        Mode::TriangleFan => "TRIANGLE_FAN",
    }
}

/// Parses the JSON document; a glTF 1.0 document gets an `Unsupported` error saying so.
fn parse_root(format: MeshFormat, json_bytes: &[u8]) -> Result<json::Root, ReadError> {
    serde_json::from_slice::<json::Root>(json_bytes).map_err(|e| {
        let version = serde_json::from_slice::<serde_json::Value>(json_bytes)
            .ok()
            .and_then(|v| v.pointer("/asset/version")?.as_str().map(str::to_string));
        match version {
            Some(v) if !v.starts_with('2') => error(
                format,
                ReadErrorKind::Unsupported,
                format!("glTF version {v} is not supported (only 2.0)"),
            ),
            _ => error(
                format,
                ReadErrorKind::Syntax,
                format!("invalid glTF JSON: {e}"),
            ),
        }
    })
}

/// Reads every triangle primitive of a GLB or `.gltf` document; see the module docs.
///
/// `resources(uri)` returns the bytes of an external buffer (the service passes the uploaded
/// multipart parts); it is never asked for `data:` URIs.
pub fn read_gltf(
    document_bytes: &[u8],
    resources: &dyn Fn(&str) -> Option<Vec<u8>>,
    limits: &ReadLimits,
) -> Result<GltfMeshes, ReadError> {
    let container = split_container(document_bytes)?;
    let root = parse_root(container.format, container.json)?;
    if !root.asset.version.starts_with('2') {
        return Err(error(
            container.format,
            ReadErrorKind::Unsupported,
            format!(
                "glTF version {} is not supported (only 2.0)",
                root.asset.version
            ),
        ));
    }
    if let Some(unknown) = root
        .extensions_required
        .iter()
        .find(|name| !geometry_safe_extension(name))
    {
        return Err(error(
            container.format,
            ReadErrorKind::Unsupported,
            format!(
                "the document requires the extension {unknown}, which this reader does not \
                 implement; it may change what the positions or indices mean (known: \
                 KHR_mesh_quantization, KHR_draco_mesh_compression and EXT_meshopt_compression \
                 with uncompressed fallbacks, and extensions of materials, textures, lights, \
                 instancing, animation and metadata)"
            ),
        ));
    }
    let mut reader = Reader {
        source: Source::new(&root, container, resources),
        format: container.format,
        max_vertices: limits.max_vertices.min(MAX_ELEMENTS),
        max_triangles: limits.max_triangles.min(MAX_ELEMENTS),
        total_vertices: 0,
        total_triangles: 0,
        out: GltfMeshes::default(),
        first_non_triangle: None,
    };
    for (m, mesh) in root.meshes.iter().enumerate() {
        reader.mesh(m, mesh)?;
    }
    let Reader {
        out,
        first_non_triangle,
        format,
        ..
    } = reader;
    if out.meshes.is_empty() {
        return Err(match (root.meshes.is_empty(), first_non_triangle) {
            (true, _) => error(format, ReadErrorKind::Empty, "the document has no meshes"),
            (false, Some(first)) => error(
                format,
                ReadErrorKind::Unsupported,
                format!("the document has no triangles to compute on: {first}"),
            ),
            (false, None) => error(
                format,
                ReadErrorKind::Empty,
                format!("the document has no triangles: {}", out.skipped.join("; ")),
            ),
        });
    }
    Ok(out)
}

/// Whether a required extension leaves the meshes' positions and indices readable as plain
/// glTF: those the reader implements (quantization; Draco and meshopt, which are refused per
/// primitive when they have no fallback) and those about materials, textures, lights,
/// instancing, animation and metadata. The glTF specification asks a loader to refuse any other
/// required extension, since it may change what the data means.
fn geometry_safe_extension(name: &str) -> bool {
    const PREFIXES: [&str; 4] = [
        "KHR_materials_",
        "KHR_texture_",
        "EXT_texture_",
        "KHR_lights_",
    ];
    const NAMES: [&str; 8] = [
        "KHR_mesh_quantization",
        "KHR_draco_mesh_compression",
        "EXT_meshopt_compression",
        "KHR_meshopt_compression",
        "EXT_mesh_gpu_instancing",
        "KHR_animation_pointer",
        "KHR_xmp_json_ld",
        "KHR_node_visibility",
    ];
    NAMES.contains(&name) || PREFIXES.iter().any(|p| name.starts_with(p))
}

/// Decodes vertex-attribute accessors (a NORMAL, a TANGENT, ...) of the document that
/// [`read_gltf`] read: for each `(accessor, components)` request, the accessor's elements as
/// `components` f64 values each, flat, in accessor order (sparse substitutions applied,
/// normalized integers dequantized as for POSITION, zeros for an accessor without a buffer
/// view). Component types FLOAT, BYTE, UNSIGNED_BYTE, SHORT and UNSIGNED_SHORT are accepted,
/// `components` must be 1 to 4 and match the accessor's type. Buffers are loaded once for all
/// requests. The glTF writers use this to read the attributes they rewrite.
///
/// # Errors
/// The reader's: a missing accessor, buffer view or buffer, a range that does not fit, a
/// component type or type other than asked, a sparse index out of range.
pub fn read_vertex_attributes(
    document_bytes: &[u8],
    resources: &dyn Fn(&str) -> Option<Vec<u8>>,
    requests: &[(usize, usize)],
) -> Result<Vec<Vec<f64>>, ReadError> {
    let container = split_container(document_bytes)?;
    let root = parse_root(container.format, container.json)?;
    let mut source = Source::new(&root, container, resources);
    let mut out = Vec::with_capacity(requests.len());
    for &(accessor, components) in requests {
        let role = format!("vertex attribute accessor {accessor}");
        if !(1..=4).contains(&components) {
            return Err(error(
                container.format,
                ReadErrorKind::Syntax,
                format!("{role}: {components} components asked (1 to 4)"),
            ));
        }
        source.accessor(accessor, &role)?;
        source.prepare(accessor, &role)?;
        let layout = source.layout(accessor, &role, components, &VERTEX_COMPONENT_TYPES)?;
        let values = layout.flat_f64().map_err(|k| {
            error(
                container.format,
                ReadErrorKind::Syntax,
                format!(
                    "accessor {accessor} ({role}): sparse index {k} is not below the accessor count"
                ),
            )
        })?;
        out.push(values);
    }
    Ok(out)
}

struct Reader<'a> {
    source: Source<'a>,
    format: MeshFormat,
    max_vertices: usize,
    max_triangles: usize,
    total_vertices: usize,
    total_triangles: usize,
    out: GltfMeshes,
    /// The first "mesh M primitive P: mode LINES ..." line, for the error if nothing is left.
    first_non_triangle: Option<String>,
}

/// Triangles of one primitive, appended to a mesh.
struct Assembled {
    degenerate: usize,
}

impl Reader<'_> {
    fn err(&self, kind: ReadErrorKind, message: String) -> ReadError {
        error(self.format, kind, message)
    }

    fn too_large(&self, what: &str, limit: usize) -> ReadError {
        self.err(
            ReadErrorKind::TooLarge { limit },
            format!("the document has more than {limit} {what} (the limit)"),
        )
    }

    fn layout_err(&self, role: &str, accessor: usize, sparse_index: u64) -> ReadError {
        self.err(
            ReadErrorKind::Syntax,
            format!("accessor {accessor} ({role}): sparse index {sparse_index} is not below the accessor count"),
        )
    }

    fn mesh(&mut self, m: usize, mesh: &json::Mesh) -> Result<(), ReadError> {
        let mut read = ReadMesh::default();
        let mut ranges = Vec::new();
        // POSITION accessor -> (first_vertex, count) within this mesh.
        let mut seen: HashMap<usize, (usize, usize)> = HashMap::new();
        for (p, primitive) in mesh.primitives.iter().enumerate() {
            let who = format!("mesh {m} primitive {p}");
            let Checked::Valid(mode) = primitive.mode else {
                return Err(self.err(ReadErrorKind::Syntax, format!("{who} has an invalid mode")));
            };
            if !matches!(
                mode,
                Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
            ) {
                let line = format!("{who}: mode {} is not a surface; skipped", mode_name(mode));
                self.first_non_triangle.get_or_insert_with(|| line.clone());
                self.out.skipped.push(line);
                continue;
            }
            let Some(position) = primitive
                .attributes
                .get(&Checked::Valid(Semantic::Positions))
            else {
                self.out
                    .skipped
                    .push(format!("{who}: no POSITION attribute; skipped"));
                continue;
            };
            let position = position.value();
            self.check_draco(&who, primitive, position)?;

            let role = format!("POSITION of {who}");
            let (first_vertex, vertex_count) = match seen.get(&position) {
                Some(&range) => range,
                None => {
                    let values = self.positions(&who, &role, position)?;
                    let range = (read.positions.len(), values.len());
                    read.positions.extend_from_slice(&values);
                    seen.insert(position, range);
                    range
                }
            };
            ranges.push(PrimitiveRange {
                primitive_index: p,
                first_vertex,
                vertex_count,
                position_accessor: position,
            });

            let assembled = self.triangles(
                &who,
                primitive,
                mode,
                first_vertex,
                vertex_count,
                &mut read.triangles,
            )?;
            if assembled.degenerate > 0 {
                self.out.skipped.push(format!(
                    "{who}: {} degenerate triangles (a repeated index) dropped",
                    assembled.degenerate
                ));
            }
        }
        if ranges.is_empty() {
            return Ok(());
        }
        if read.triangles.is_empty() {
            self.out
                .skipped
                .push(format!("mesh {m}: no triangles; skipped"));
            return Ok(());
        }
        self.out.meshes.push(GltfMesh {
            mesh_index: m,
            name: mesh.name.clone(),
            mesh: read,
            primitives: ranges,
        });
        Ok(())
    }

    /// Rejects a Draco-compressed primitive unless its uncompressed fallback can be read.
    fn check_draco(
        &self,
        who: &str,
        primitive: &json::mesh::Primitive,
        position: usize,
    ) -> Result<(), ReadError> {
        let compressed = primitive
            .extensions
            .as_ref()
            .is_some_and(|e| e.others.contains_key(DRACO_EXTENSION));
        if !compressed {
            return Ok(());
        }
        let has_data = |a: usize| {
            self.source
                .root
                .accessors
                .get(a)
                .is_some_and(|a| a.buffer_view.is_some() || a.sparse.is_some())
        };
        let fallback = !self.source.requires(DRACO_EXTENSION)
            && has_data(position)
            && primitive.indices.is_none_or(|i| has_data(i.value()));
        if fallback {
            return Ok(());
        }
        Err(self.err(
            ReadErrorKind::Unsupported,
            format!("{who} is compressed with {DRACO_EXTENSION}, which is not supported, and has no uncompressed fallback"),
        ))
    }

    /// Decodes a POSITION accessor, after checking the vertex limit.
    fn positions(
        &mut self,
        who: &str,
        role: &str,
        position: usize,
    ) -> Result<Vec<[f64; 3]>, ReadError> {
        let count = self.source.accessor(position, role)?.count.0;
        if count > (self.max_vertices - self.total_vertices) as u64 {
            return Err(self.too_large("vertices", self.max_vertices));
        }
        self.source.prepare(position, role)?;
        let layout = self
            .source
            .layout(position, role, 3, &VERTEX_COMPONENT_TYPES)?;
        let values = layout
            .vec3()
            .map_err(|k| self.layout_err(role, position, k))?;
        if let Some(k) = values
            .par_iter()
            .position_first(|p| !p.iter().all(|c| c.is_finite()))
        {
            return Err(self.err(
                ReadErrorKind::NonFinite,
                format!(
                    "{who}: element {k} of POSITION accessor {position} has a non-finite coordinate {:?}",
                    values[k]
                ),
            ));
        }
        self.total_vertices += values.len();
        Ok(values)
    }

    /// Appends the primitive's triangles, offset by `first_vertex`, to `out`.
    fn triangles(
        &mut self,
        who: &str,
        primitive: &json::mesh::Primitive,
        mode: Mode,
        first_vertex: usize,
        vertex_count: usize,
        out: &mut Vec<[u32; 3]>,
    ) -> Result<Assembled, ReadError> {
        let index_accessor = primitive.indices.map(|i| i.value());
        let role = format!("indices of {who}");
        let n = match index_accessor {
            None => vertex_count as u64,
            Some(i) => self.source.accessor(i, &role)?.count.0,
        };
        let triangle_count = match mode {
            Mode::Triangles => n / 3,
            _ => n.saturating_sub(2),
        };
        if triangle_count > (self.max_triangles - self.total_triangles) as u64 {
            return Err(self.too_large("triangles", self.max_triangles));
        }
        let triangle_count = triangle_count as usize;
        let used = match mode {
            Mode::Triangles => 3 * triangle_count,
            _ if triangle_count == 0 => 0,
            _ => triangle_count + 2,
        };
        if mode == Mode::Triangles && n % 3 != 0 {
            self.out.skipped.push(format!(
                "{who}: {} indices after the last whole triangle ignored",
                n % 3
            ));
        }
        let indices = match index_accessor {
            None => None,
            Some(i) => {
                self.source.prepare(i, &role)?;
                let layout: Layout = self.source.layout(i, &role, 1, &INDEX_COMPONENT_TYPES)?;
                let indices = layout.indices().map_err(|k| self.layout_err(&role, i, k))?;
                if let Some(k) = indices[..used]
                    .par_iter()
                    .position_first(|&v| v as usize >= vertex_count)
                {
                    return Err(self.err(
                        ReadErrorKind::IndexOutOfRange,
                        format!(
                            "{who}: index {} (element {k} of indices accessor {i}) is out of range: \
                             the POSITION accessor has {vertex_count} vertices",
                            indices[k]
                        ),
                    ));
                }
                Some(indices)
            }
        };
        let index = |k: usize| indices.as_ref().map_or(k as u32, |v| v[k]);
        let offset = first_vertex as u32;
        let before = out.len();
        out.reserve(triangle_count);
        for t in 0..triangle_count {
            let tri = match mode {
                Mode::Triangles => [index(3 * t), index(3 * t + 1), index(3 * t + 2)],
                Mode::TriangleStrip => [index(t), index(t + 1 + t % 2), index(t + 2 - t % 2)],
                _ => [index(t + 1), index(t + 2), index(0)],
            };
            if tri[0] != tri[1] && tri[1] != tri[2] && tri[0] != tri[2] {
                out.push(tri.map(|v| v + offset));
            }
        }
        let added = out.len() - before;
        self.total_triangles += added;
        Ok(Assembled {
            degenerate: triangle_count - added,
        })
    }
}
