//! A strict, bounded PLY reader (ASCII, `binary_little_endian`, `binary_big_endian`): bytes in,
//! triangle arrays out.
//!
//! Output conventions (as for every reader in [`crate::formats`]):
//! - `positions` follows the records of the `vertex` element exactly, unreferenced ones
//!   included; `x`, `y` and `z` may have any scalar type (`float`, `double`, `int`, `uchar`, ...)
//!   and are widened to `f64`; every other vertex property (normals, colours, ...) is ignored.
//! - `triangles` come from the `vertex_indices` (or `vertex_index`) list of the `face` element,
//!   with any integer count and index types; polygons are fan-triangulated from their first
//!   vertex, `(v0, v1, v2), (v0, v2, v3), ...`, which keeps their winding. Other face properties
//!   and all other elements (`edge`, `material`, ...) are skipped, in any element order.
//!
//! Errors: header problems carry the header line (`Location::Line`, 1-based). ASCII payload
//! problems carry the line too and name the record (`"face 12 ..."`). Binary payload problems
//! carry `Location::Element("vertex" | "face", i)` (0-based records), or the byte offset where
//! the data ends (`Location::Offset`) for a truncated file and for errors in other elements.
//!
//! Allocation is bounded before any payload is read: declared counts are checked against
//! [`ReadLimits`], and capacities are further capped by what the remaining bytes can hold at the
//! minimum record size (a binary vertex record of three `uchar`s is 3 bytes; an ASCII token
//! needs at least two bytes with its separator), so a 100-byte file declaring four billion
//! vertices allocates nothing and fails where its data ends.
//!
//! Why hand-written rather than `ply-rs-bw` (whose writer the tests use to cross-check): its
//! header model is an `IndexMap` keyed by name, so a duplicated element or property name
//! silently collapses and changes the record layout; its payload reader reports binary errors
//! as a running "line" counter rather than a byte offset or record index, decodes every record
//! through string-keyed setters into a per-element `Vec` (one more copy of the mesh), and its
//! ASCII grammar rejects numbers such as `.5`, `1.` or `nan` with a generic message. The format is
//! small; decoding straight into the output arrays is simpler than adapting around those.
//!
//! The header is bounded too: at most [`MAX_HEADER_BYTES`] bytes (64 KiB) and
//! [`MAX_HEADER_LINES`] lines (4096, `ply` and `end_header` included, so also at most that many
//! elements and properties); a longer one is refused as [`ReadErrorKind::TooLarge`] at the first
//! line past the limit, before the rest is scanned. Real headers take a few dozen lines; the
//! bound keeps a crafted header of a hundred thousand empty elements from costing more than
//! reading a mesh. Duplicate element and property names are found through hash sets, so header
//! parsing is linear in its length.
//!
//! Accepted header syntax: `ply`, then lines `format <encoding> 1.x`, `comment ...`,
//! `obj_info ...`, `element <name> <count>`, `property <type> <name>`,
//! `property list <count type> <item type> <name>`, `end_header`. Type names are the classic
//! ones (`char uchar short ushort int uint float double`) and the sized ones (`int8 uint8 int16
//! uint16 int32 uint32 float32 float64`). Lines end with `\n` or `\r\n`; blank header lines are
//! allowed; comments may hold any bytes. In ASCII payloads every record is one line (blank lines
//! are skipped); `nan` and `inf` are read and then rejected as non-finite coordinates. Bytes after
//! the last declared element are ignored.

use hashbrown::HashSet;

use crate::formats::read::{
    FormatErrors, Location, MeshFormat, ReadError, ReadErrorKind, ReadLimits, ReadMesh,
};
use crate::formats::text::{Records, first_repeat, parse_f64, parse_int, quote, tokens};

const PLY: FormatErrors = FormatErrors(MeshFormat::Ply);

/// Most bytes of a header, from `ply` to the end of the `end_header` line (module docs).
pub const MAX_HEADER_BYTES: usize = 64 * 1024;
/// Most lines of a header, `ply` and `end_header` included (module docs).
pub const MAX_HEADER_LINES: usize = 4096;

/// Reads a PLY file held in memory; see the module docs.
pub fn read_ply(bytes: &[u8], limits: &ReadLimits) -> Result<ReadMesh, ReadError> {
    let header = parse_header(bytes)?;
    let plan = Plan::new(&header, limits)?;
    let payload = &bytes[header.payload_start..];
    let remaining = payload.len();

    // Capacities trust a declared count only as far as the remaining bytes can hold it.
    let per_token = if header.encoding == Encoding::Ascii {
        2
    } else {
        1
    };
    let vertex_capacity = plan.vertex.map_or(0, |v| {
        let element = &header.elements[v];
        element
            .count
            .min(remaining / (min_record_size(element, header.encoding) * per_token).max(1))
    });
    let triangle_capacity = plan.face.map_or(0, |f| {
        let element = &header.elements[f];
        // A face that yields a triangle holds at least 3 indices beyond the minimum record.
        let indices = match header.encoding {
            Encoding::Ascii => 3 * per_token,
            _ => 3 * plan.index_item.map_or(1, Scalar::size),
        };
        let minimum = min_record_size(element, header.encoding) * per_token + indices;
        element
            .count
            .min(remaining / minimum.max(1))
            .min(limits.max_triangles)
    });
    let mut out = Output {
        positions: Vec::with_capacity(vertex_capacity),
        triangles: Vec::with_capacity(triangle_capacity),
        polygon: Vec::with_capacity(16),
        max_triangles: limits.max_triangles,
        vertex_count: plan.vertex_count,
    };

    match header.encoding {
        Encoding::Ascii => read_ascii(payload, header.lines + 1, &header, &plan, &mut out)?,
        Encoding::BinaryLittleEndian | Encoding::BinaryBigEndian => {
            let mut cursor = Cursor {
                bytes,
                pos: header.payload_start,
                big: header.encoding == Encoding::BinaryBigEndian,
            };
            read_binary(&mut cursor, &header, &plan, &mut out)?;
        }
    }

    if out.positions.is_empty() {
        let message = match plan.vertex {
            None => "the file has no `vertex` element",
            Some(_) => "the `vertex` element has no records",
        };
        return Err(PLY.empty(message));
    }
    if out.triangles.is_empty() {
        let message = match plan.face {
            None => "the file has no `face` element",
            Some(_) => "the `face` element has no records",
        };
        return Err(PLY.empty(message));
    }
    Ok(ReadMesh {
        positions: out.positions,
        triangles: out.triangles,
    })
}

// ---------------------------------------------------------------------------------------------
// Header
// ---------------------------------------------------------------------------------------------

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Scalar {
    Char,
    UChar,
    Short,
    UShort,
    Int,
    UInt,
    Float,
    Double,
}

impl Scalar {
    fn from_name(name: &[u8]) -> Option<Self> {
        Some(match name {
            b"char" | b"int8" => Self::Char,
            b"uchar" | b"uint8" => Self::UChar,
            b"short" | b"int16" => Self::Short,
            b"ushort" | b"uint16" => Self::UShort,
            b"int" | b"int32" => Self::Int,
            b"uint" | b"uint32" => Self::UInt,
            b"float" | b"float32" => Self::Float,
            b"double" | b"float64" => Self::Double,
            _ => return None,
        })
    }

    pub(super) fn size(self) -> usize {
        match self {
            Self::Char | Self::UChar => 1,
            Self::Short | Self::UShort => 2,
            Self::Int | Self::UInt | Self::Float => 4,
            Self::Double => 8,
        }
    }

    pub(super) fn is_integer(self) -> bool {
        !matches!(self, Self::Float | Self::Double)
    }

    /// Decodes one value from exactly `self.size()` bytes. Every PLY scalar, the 32-bit
    /// integers included, is exact in `f64`.
    #[inline]
    pub(super) fn decode(self, b: &[u8], big: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:literal) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                if big {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                }
            }};
        }
        match self {
            Self::Char => f64::from(b[0] as i8),
            Self::UChar => f64::from(b[0]),
            Self::Short => f64::from(get!(i16, 2)),
            Self::UShort => f64::from(get!(u16, 2)),
            Self::Int => f64::from(get!(i32, 4)),
            Self::UInt => f64::from(get!(u32, 4)),
            Self::Float => f64::from(get!(f32, 4)),
            Self::Double => get!(f64, 8),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum PropertyType {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug, Clone)]
pub(super) struct Property {
    pub(super) name: String,
    pub(super) ty: PropertyType,
}

#[derive(Debug, Clone)]
pub(super) struct Element {
    pub(super) name: String,
    pub(super) count: usize,
    pub(super) properties: Vec<Property>,
    /// Header line of the `element` statement.
    pub(super) line: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Encoding {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

/// A parsed header: what [`read_ply`] and the smoothed rewrite ([`super::rewrite`]) walk the
/// payload by.
#[derive(Debug, Clone)]
pub(super) struct Header {
    pub(super) encoding: Encoding,
    pub(super) elements: Vec<Element>,
    /// Byte offset of the first payload byte (just after the `end_header` line).
    pub(super) payload_start: usize,
    /// Lines in the header, `end_header` included.
    pub(super) lines: usize,
}

/// Bytes (binary) or tokens (ASCII) of the smallest possible record: scalars and list counts,
/// every list empty.
fn min_record_size(element: &Element, encoding: Encoding) -> usize {
    element
        .properties
        .iter()
        .map(|p| match (p.ty, encoding) {
            (_, Encoding::Ascii) => 1,
            (PropertyType::Scalar(t), _) => t.size(),
            (PropertyType::List { count, .. }, _) => count.size(),
        })
        .sum()
}

/// Parses and checks the header (syntax, types, repeated names, the size bounds of the module
/// docs); the payload is not looked at.
pub(super) fn parse_header(bytes: &[u8]) -> Result<Header, ReadError> {
    let first_line_end = if bytes.starts_with(b"ply\n") {
        4
    } else if bytes.starts_with(b"ply\r\n") {
        5
    } else {
        return Err(PLY.syntax(
            Location::Line(1),
            "not a PLY file: the first line must be `ply`".into(),
        ));
    };
    let mut pos = first_line_end;
    let mut line = 1;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    // Names seen, so that a repeat is found in constant time (a linear scan made a header of
    // many elements or properties quadratic).
    let mut element_names: HashSet<String> = HashSet::new();
    let mut property_names: HashSet<String> = HashSet::new();
    let header_end = bytes.len().min(MAX_HEADER_BYTES);
    loop {
        line += 1;
        if line > MAX_HEADER_LINES {
            return Err(PLY.too_large(
                MAX_HEADER_LINES,
                Location::Line(line),
                format!(
                    "the header has more than {MAX_HEADER_LINES} lines, the limit on a PLY header"
                ),
            ));
        }
        let Some(len) = memchr::memchr(b'\n', &bytes[pos..header_end]) else {
            if bytes.len() > MAX_HEADER_BYTES {
                return Err(PLY.too_large(
                    MAX_HEADER_BYTES,
                    Location::Line(line),
                    format!(
                        "the header is longer than {MAX_HEADER_BYTES} bytes, the limit on a PLY \
                         header"
                    ),
                ));
            }
            return Err(PLY.syntax(
                Location::Line(line),
                "the header ends without an `end_header` line".into(),
            ));
        };
        let text = &bytes[pos..pos + len];
        pos += len + 1;
        let mut fields = tokens(text);
        let Some(keyword) = fields.next() else {
            continue; // blank line
        };
        let fields: Vec<&[u8]> = match keyword {
            b"comment" | b"obj_info" => continue,
            b"end_header" => break,
            _ => fields.collect(),
        };
        let at = Location::Line(line);
        match (keyword, fields.as_slice()) {
            (b"format", [name, version]) => {
                if encoding.is_some() {
                    return Err(PLY.syntax(at, "a second `format` line".into()));
                }
                encoding = Some(match *name {
                    b"ascii" => Encoding::Ascii,
                    b"binary_little_endian" => Encoding::BinaryLittleEndian,
                    b"binary_big_endian" => Encoding::BinaryBigEndian,
                    _ => {
                        return Err(PLY.syntax(at, format!("unknown PLY encoding {}", quote(name))));
                    }
                });
                if !(*version == b"1" || version.starts_with(b"1.")) {
                    return Err(PLY.at(
                        ReadErrorKind::Unsupported,
                        at,
                        format!("PLY version {} (only 1.x is read)", quote(version)),
                    ));
                }
            }
            (b"element", [name, count]) => {
                let name = String::from_utf8_lossy(name).into_owned();
                if !element_names.insert(name.clone()) {
                    return Err(PLY.syntax(at, format!("element `{name}` is declared twice")));
                }
                property_names.clear();
                let count = std::str::from_utf8(count)
                    .ok()
                    .and_then(|c| c.parse::<usize>().ok())
                    .ok_or_else(|| {
                        PLY.syntax(at, format!("{} is not an element count", quote(count)))
                    })?;
                elements.push(Element {
                    name,
                    count,
                    properties: Vec::new(),
                    line,
                });
            }
            (b"property", rest) => {
                let Some(element) = elements.last_mut() else {
                    return Err(PLY.syntax(at, "a property before any `element` line".into()));
                };
                let type_of = |name: &[u8]| {
                    Scalar::from_name(name).ok_or_else(|| {
                        PLY.syntax(at, format!("unknown property type {}", quote(name)))
                    })
                };
                let (ty, name) = match rest {
                    [b"list", count, item, name] => {
                        let count = type_of(count)?;
                        if !count.is_integer() {
                            return Err(
                                PLY.syntax(at, "a list count must have an integer type".into())
                            );
                        }
                        (
                            PropertyType::List {
                                count,
                                item: type_of(item)?,
                            },
                            name,
                        )
                    }
                    [ty, name] if *ty != b"list" => (PropertyType::Scalar(type_of(ty)?), name),
                    _ => {
                        return Err(PLY.syntax(
                            at,
                            "expected `property <type> <name>` or \
                             `property list <count type> <item type> <name>`"
                                .into(),
                        ));
                    }
                };
                let name = String::from_utf8_lossy(name).into_owned();
                if !property_names.insert(name.clone()) {
                    return Err(PLY.syntax(
                        at,
                        format!(
                            "property `{name}` of element `{}` is declared twice",
                            element.name
                        ),
                    ));
                }
                element.properties.push(Property { name, ty });
            }
            _ => {
                return Err(PLY.syntax(
                    at,
                    format!("unexpected header line starting with {}", quote(keyword)),
                ));
            }
        }
    }
    let Some(encoding) = encoding else {
        return Err(PLY.syntax(
            Location::Line(line),
            "the header has no `format` line".into(),
        ));
    };
    Ok(Header {
        encoding,
        elements,
        payload_start: pos,
        lines: line,
    })
}

/// What the reader takes from which element and property.
struct Plan {
    vertex: Option<usize>,
    /// Property index of `x`, `y`, `z` in the vertex element.
    axes: [usize; 3],
    face: Option<usize>,
    /// Property index of the face's vertex index list.
    indices: usize,
    index_item: Option<Scalar>,
    vertex_count: usize,
}

impl Plan {
    fn new(header: &Header, limits: &ReadLimits) -> Result<Self, ReadError> {
        let find = |name: &str| header.elements.iter().position(|e| e.name == name);
        let vertex = find("vertex");
        let face = find("face");
        let mut axes = [0; 3];
        let mut vertex_count = 0;
        if let Some(v) = vertex {
            let element = &header.elements[v];
            let at = Location::Line(element.line);
            for (axis, name) in axes.iter_mut().zip(["x", "y", "z"]) {
                let Some(k) = element.properties.iter().position(|p| p.name == name) else {
                    return Err(PLY.at(
                        ReadErrorKind::Unsupported,
                        at,
                        format!(
                            "the vertex element has no `{name}` property (only 3D positions x, y, z are read)"
                        ),
                    ));
                };
                if let PropertyType::List { .. } = element.properties[k].ty {
                    return Err(PLY.syntax(
                        at,
                        format!("vertex property `{name}` is a list, not a scalar"),
                    ));
                }
                *axis = k;
            }
            let max = limits.max_vertices.min(u32::MAX as usize);
            PLY.check_limit(element.count, max, at, || {
                format!(
                    "the header declares {} vertices; the limit is {max}",
                    element.count
                )
            })?;
            vertex_count = element.count;
        }
        let mut indices = 0;
        let mut index_item = None;
        if let Some(f) = face {
            let element = &header.elements[f];
            let at = Location::Line(element.line);
            let Some(k) = element
                .properties
                .iter()
                .position(|p| p.name == "vertex_indices" || p.name == "vertex_index")
            else {
                return Err(PLY.syntax(
                    at,
                    "the face element has no `vertex_indices` (or `vertex_index`) property".into(),
                ));
            };
            match element.properties[k].ty {
                PropertyType::List { item, .. } if item.is_integer() => index_item = Some(item),
                PropertyType::List { .. } => {
                    return Err(
                        PLY.syntax(at, "face vertex indices must have an integer type".into())
                    );
                }
                PropertyType::Scalar(_) => {
                    return Err(PLY.syntax(
                        at,
                        format!(
                            "face property `{}` must be a list",
                            element.properties[k].name
                        ),
                    ));
                }
            }
            indices = k;
            // Every face yields at least one triangle.
            PLY.check_limit(element.count, limits.max_triangles, at, || {
                format!(
                    "the header declares {} faces; the limit is {} triangles",
                    element.count, limits.max_triangles
                )
            })?;
        }
        Ok(Self {
            vertex,
            axes,
            face,
            indices,
            index_item,
            vertex_count,
        })
    }

    fn axis_of(&self, property: usize) -> Option<usize> {
        self.axes.iter().position(|&k| k == property)
    }
}

// ---------------------------------------------------------------------------------------------
// Payload
// ---------------------------------------------------------------------------------------------

struct Output {
    positions: Vec<[f64; 3]>,
    triangles: Vec<[u32; 3]>,
    /// Scratch for the face being read.
    polygon: Vec<u32>,
    max_triangles: usize,
    vertex_count: usize,
}

impl Output {
    /// Checks a vertex (the `i`-th) and appends it.
    fn push_vertex(
        &mut self,
        p: [f64; 3],
        i: usize,
        at: impl Fn() -> Location,
    ) -> Result<(), ReadError> {
        if let Some(axis) = p.iter().position(|c| !c.is_finite()) {
            return Err(PLY.at(
                ReadErrorKind::NonFinite,
                at(),
                format!(
                    "vertex {i} has a non-finite coordinate ({} = {})",
                    ["x", "y", "z"][axis],
                    p[axis]
                ),
            ));
        }
        self.positions.push(p);
        Ok(())
    }

    /// Checks an index of face `i` and appends it to the polygon.
    fn push_index(
        &mut self,
        index: f64,
        i: usize,
        at: impl Fn() -> Location,
    ) -> Result<(), ReadError> {
        if !(index >= 0.0 && index < self.vertex_count as f64) {
            return Err(PLY.at(
                ReadErrorKind::IndexOutOfRange,
                at(),
                format!(
                    "face {i} refers to vertex {index} but the file declares {} vertices",
                    self.vertex_count
                ),
            ));
        }
        self.polygon.push(index as u32);
        Ok(())
    }

    /// Validates the polygon of face `i` and appends its fan triangles.
    fn finish_face(&mut self, i: usize, at: impl Fn() -> Location) -> Result<(), ReadError> {
        let polygon = &self.polygon;
        if let Some(v) = first_repeat(polygon) {
            return Err(PLY.at(
                ReadErrorKind::RepeatedVertex,
                at(),
                format!("face {i} uses vertex {v} more than once"),
            ));
        }
        let n = polygon.len() - 2;
        if self.triangles.len() + n > self.max_triangles {
            return Err(PLY.too_large(
                self.max_triangles,
                at(),
                format!(
                    "face {i} takes the mesh past the limit of {} triangles",
                    self.max_triangles
                ),
            ));
        }
        let v0 = polygon[0];
        self.triangles
            .extend(polygon[1..].windows(2).map(|w| [v0, w[0], w[1]]));
        Ok(())
    }
}

fn too_few_indices(n: usize, i: usize, at: Location) -> ReadError {
    PLY.syntax(
        at,
        format!("face {i} has {n} vertices; at least 3 are needed"),
    )
}

/// A position in the whole file (offsets in errors are file offsets).
struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
    big: bool,
}

impl<'a> Cursor<'a> {
    #[inline]
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n)?;
        let slice = self.bytes.get(self.pos..end)?;
        self.pos = end;
        Some(slice)
    }

    #[inline]
    fn scalar(&mut self, ty: Scalar) -> Option<f64> {
        let big = self.big;
        self.take(ty.size()).map(|b| ty.decode(b, big))
    }
}

fn read_binary(
    cursor: &mut Cursor<'_>,
    header: &Header,
    plan: &Plan,
    out: &mut Output,
) -> Result<(), ReadError> {
    let file_len = cursor.bytes.len();
    for (e, element) in header.elements.iter().enumerate() {
        let truncated = |i: usize| {
            PLY.syntax(
                Location::Offset(file_len as u64),
                format!(
                    "the file ends inside {} record {i} (the header declares {})",
                    element.name, element.count
                ),
            )
        };
        let is_vertex = plan.vertex == Some(e);
        let is_face = plan.face == Some(e);
        if element.properties.is_empty() {
            continue; // empty records, however many: nothing to read
        }
        for i in 0..element.count {
            let mut p = [0.0; 3];
            for (k, property) in element.properties.iter().enumerate() {
                let start = cursor.pos;
                match property.ty {
                    PropertyType::Scalar(ty) => {
                        let value = cursor.scalar(ty).ok_or_else(|| truncated(i))?;
                        if is_vertex && let Some(axis) = plan.axis_of(k) {
                            p[axis] = value;
                        }
                    }
                    PropertyType::List { count, item } => {
                        let n = cursor.scalar(count).ok_or_else(|| truncated(i))?;
                        if n < 0.0 {
                            let at = if is_vertex {
                                Location::Element("vertex", i)
                            } else if is_face {
                                Location::Element("face", i)
                            } else {
                                Location::Offset(start as u64)
                            };
                            return Err(PLY.syntax(
                                at,
                                format!(
                                    "list `{}` of {} record {i} has a negative length ({n})",
                                    property.name, element.name
                                ),
                            ));
                        }
                        let n = n as usize;
                        if is_face && k == plan.indices {
                            if n < 3 {
                                return Err(too_few_indices(n, i, Location::Element("face", i)));
                            }
                            let size = item.size();
                            let data = n
                                .checked_mul(size)
                                .and_then(|len| cursor.take(len))
                                .ok_or_else(|| truncated(i))?;
                            out.polygon.clear();
                            for b in data.chunks_exact(size) {
                                let index = item.decode(b, cursor.big);
                                out.push_index(index, i, || Location::Element("face", i))?;
                            }
                        } else {
                            n.checked_mul(item.size())
                                .and_then(|len| cursor.take(len))
                                .ok_or_else(|| truncated(i))?;
                        }
                    }
                }
            }
            if is_vertex {
                out.push_vertex(p, i, || Location::Element("vertex", i))?;
            } else if is_face {
                out.finish_face(i, || Location::Element("face", i))?;
            }
        }
    }
    Ok(())
}

fn read_ascii(
    payload: &[u8],
    first_line: usize,
    header: &Header,
    plan: &Plan,
    out: &mut Output,
) -> Result<(), ReadError> {
    let mut lines = Records::new(payload, first_line, None);
    for (e, element) in header.elements.iter().enumerate() {
        let is_vertex = plan.vertex == Some(e);
        let is_face = plan.face == Some(e);
        let what = match (is_vertex, is_face) {
            (true, _) => "vertex".to_string(),
            (_, true) => "face".to_string(),
            _ => format!("`{}` record", element.name),
        };
        if element.properties.is_empty() {
            continue; // empty records take no line
        }
        for i in 0..element.count {
            let Some((text, line)) = lines.next_record() else {
                return Err(PLY.syntax(
                    Location::Line(lines.line().max(1)),
                    format!(
                        "the file ends before {what} {i} (the header declares {} `{}` records)",
                        element.count, element.name
                    ),
                ));
            };
            if !is_vertex && !is_face {
                continue; // skipped elements are not validated
            }
            let at = || Location::Line(line);
            let mut fields = tokens(text);
            let mut next = |name: &str| {
                fields.next().ok_or_else(|| {
                    PLY.syntax(at(), format!("{what} {i} ends before property `{name}`"))
                })
            };
            let mut p = [0.0; 3];
            for (k, property) in element.properties.iter().enumerate() {
                let token = next(&property.name)?;
                let not_a = |kind: &str| {
                    PLY.syntax(
                        at(),
                        format!(
                            "{what} {i}: {} is not {kind} (property `{}`)",
                            quote(token),
                            property.name
                        ),
                    )
                };
                match property.ty {
                    PropertyType::Scalar(_) => {
                        let value = parse_f64(token).ok_or_else(|| not_a("a number"))?;
                        if is_vertex && let Some(axis) = plan.axis_of(k) {
                            p[axis] = value;
                        }
                    }
                    PropertyType::List { .. } => {
                        let n = parse_int(token)
                            .filter(|&n| n >= 0)
                            .ok_or_else(|| not_a("a list length"))?;
                        let indices = is_face && k == plan.indices;
                        if indices {
                            if n < 3 {
                                return Err(too_few_indices(n as usize, i, at()));
                            }
                            out.polygon.clear();
                        }
                        for _ in 0..n {
                            let token = next(&property.name)?;
                            if indices {
                                let index = parse_int(token).ok_or_else(|| {
                                    PLY.syntax(
                                        at(),
                                        format!("face {i}: {} is not a vertex index", quote(token)),
                                    )
                                })?;
                                out.push_index(index as f64, i, at)?;
                            } else {
                                parse_f64(token).ok_or_else(|| {
                                    PLY.syntax(
                                        at(),
                                        format!(
                                            "{what} {i}: {} is not a number (list `{}`)",
                                            quote(token),
                                            property.name
                                        ),
                                    )
                                })?;
                            }
                        }
                    }
                }
            }
            if fields.next().is_some() {
                return Err(PLY.syntax(
                    at(),
                    format!(
                        "{what} {i} has more values than its {} properties declare",
                        element.properties.len()
                    ),
                ));
            }
            if is_vertex {
                out.push_vertex(p, i, at)?;
            } else {
                out.finish_face(i, at)?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests;
