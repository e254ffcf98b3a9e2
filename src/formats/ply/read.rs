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

use crate::formats::read::{Location, MeshFormat, ReadError, ReadErrorKind, ReadLimits, ReadMesh};
use crate::formats::text::{Records, first_repeat, parse_f64, parse_int, quote, tokens};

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
        return Err(empty(message));
    }
    if out.triangles.is_empty() {
        let message = match plan.face {
            None => "the file has no `face` element",
            Some(_) => "the `face` element has no records",
        };
        return Err(empty(message));
    }
    Ok(ReadMesh {
        positions: out.positions,
        triangles: out.triangles,
    })
}

fn error(kind: ReadErrorKind, location: Location, message: String) -> ReadError {
    ReadError {
        format: MeshFormat::Ply,
        kind,
        location: Some(location),
        message,
    }
}

fn syntax(location: Location, message: String) -> ReadError {
    error(ReadErrorKind::Syntax, location, message)
}

fn empty(message: &str) -> ReadError {
    ReadError {
        format: MeshFormat::Ply,
        kind: ReadErrorKind::Empty,
        location: None,
        message: message.into(),
    }
}

// ---------------------------------------------------------------------------------------------
// Header
// ---------------------------------------------------------------------------------------------

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scalar {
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

    fn size(self) -> usize {
        match self {
            Self::Char | Self::UChar => 1,
            Self::Short | Self::UShort => 2,
            Self::Int | Self::UInt | Self::Float => 4,
            Self::Double => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Self::Float | Self::Double)
    }

    /// Decodes one value from exactly `self.size()` bytes. Every PLY scalar, the 32-bit
    /// integers included, is exact in `f64`.
    #[inline]
    fn decode(self, b: &[u8], big: bool) -> f64 {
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
enum PropertyType {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug, Clone)]
struct Property {
    name: String,
    ty: PropertyType,
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
    /// Header line of the `element` statement.
    line: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

#[derive(Debug, Clone)]
struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    /// Byte offset of the first payload byte (just after the `end_header` line).
    payload_start: usize,
    /// Lines in the header, `end_header` included.
    lines: usize,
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

fn parse_header(bytes: &[u8]) -> Result<Header, ReadError> {
    let first_line_end = if bytes.starts_with(b"ply\n") {
        4
    } else if bytes.starts_with(b"ply\r\n") {
        5
    } else {
        return Err(syntax(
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
            return Err(error(
                ReadErrorKind::TooLarge {
                    limit: MAX_HEADER_LINES,
                },
                Location::Line(line),
                format!(
                    "the header has more than {MAX_HEADER_LINES} lines, the limit on a PLY header"
                ),
            ));
        }
        let Some(len) = memchr::memchr(b'\n', &bytes[pos..header_end]) else {
            if bytes.len() > MAX_HEADER_BYTES {
                return Err(error(
                    ReadErrorKind::TooLarge {
                        limit: MAX_HEADER_BYTES,
                    },
                    Location::Line(line),
                    format!(
                        "the header is longer than {MAX_HEADER_BYTES} bytes, the limit on a PLY \
                         header"
                    ),
                ));
            }
            return Err(syntax(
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
                    return Err(syntax(at, "a second `format` line".into()));
                }
                encoding = Some(match *name {
                    b"ascii" => Encoding::Ascii,
                    b"binary_little_endian" => Encoding::BinaryLittleEndian,
                    b"binary_big_endian" => Encoding::BinaryBigEndian,
                    _ => {
                        return Err(syntax(at, format!("unknown PLY encoding {}", quote(name))));
                    }
                });
                if !(*version == b"1" || version.starts_with(b"1.")) {
                    return Err(error(
                        ReadErrorKind::Unsupported,
                        at,
                        format!("PLY version {} (only 1.x is read)", quote(version)),
                    ));
                }
            }
            (b"element", [name, count]) => {
                let name = String::from_utf8_lossy(name).into_owned();
                if !element_names.insert(name.clone()) {
                    return Err(syntax(at, format!("element `{name}` is declared twice")));
                }
                property_names.clear();
                let count = std::str::from_utf8(count)
                    .ok()
                    .and_then(|c| c.parse::<usize>().ok())
                    .ok_or_else(|| {
                        syntax(at, format!("{} is not an element count", quote(count)))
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
                    return Err(syntax(at, "a property before any `element` line".into()));
                };
                let type_of = |name: &[u8]| {
                    Scalar::from_name(name)
                        .ok_or_else(|| syntax(at, format!("unknown property type {}", quote(name))))
                };
                let (ty, name) = match rest {
                    [b"list", count, item, name] => {
                        let count = type_of(count)?;
                        if !count.is_integer() {
                            return Err(syntax(
                                at,
                                "a list count must have an integer type".into(),
                            ));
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
                        return Err(syntax(
                            at,
                            "expected `property <type> <name>` or \
                             `property list <count type> <item type> <name>`"
                                .into(),
                        ));
                    }
                };
                let name = String::from_utf8_lossy(name).into_owned();
                if !property_names.insert(name.clone()) {
                    return Err(syntax(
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
                return Err(syntax(
                    at,
                    format!("unexpected header line starting with {}", quote(keyword)),
                ));
            }
        }
    }
    let Some(encoding) = encoding else {
        return Err(syntax(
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
                    return Err(error(
                        ReadErrorKind::Unsupported,
                        at,
                        format!(
                            "the vertex element has no `{name}` property (only 3D positions x, y, z are read)"
                        ),
                    ));
                };
                if let PropertyType::List { .. } = element.properties[k].ty {
                    return Err(syntax(
                        at,
                        format!("vertex property `{name}` is a list, not a scalar"),
                    ));
                }
                *axis = k;
            }
            let max = limits.max_vertices.min(u32::MAX as usize);
            if element.count > max {
                return Err(error(
                    ReadErrorKind::TooLarge { limit: max },
                    at,
                    format!(
                        "the header declares {} vertices; the limit is {max}",
                        element.count
                    ),
                ));
            }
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
                return Err(syntax(
                    at,
                    "the face element has no `vertex_indices` (or `vertex_index`) property".into(),
                ));
            };
            match element.properties[k].ty {
                PropertyType::List { item, .. } if item.is_integer() => index_item = Some(item),
                PropertyType::List { .. } => {
                    return Err(syntax(
                        at,
                        "face vertex indices must have an integer type".into(),
                    ));
                }
                PropertyType::Scalar(_) => {
                    return Err(syntax(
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
            if element.count > limits.max_triangles {
                return Err(error(
                    ReadErrorKind::TooLarge {
                        limit: limits.max_triangles,
                    },
                    at,
                    format!(
                        "the header declares {} faces; the limit is {} triangles",
                        element.count, limits.max_triangles
                    ),
                ));
            }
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
            return Err(error(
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
            return Err(error(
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
            return Err(error(
                ReadErrorKind::RepeatedVertex,
                at(),
                format!("face {i} uses vertex {v} more than once"),
            ));
        }
        let n = polygon.len() - 2;
        if self.triangles.len() + n > self.max_triangles {
            return Err(error(
                ReadErrorKind::TooLarge {
                    limit: self.max_triangles,
                },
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
    syntax(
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
            syntax(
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
                            return Err(syntax(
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
                return Err(syntax(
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
                    syntax(at(), format!("{what} {i} ends before property `{name}`"))
                })
            };
            let mut p = [0.0; 3];
            for (k, property) in element.properties.iter().enumerate() {
                let token = next(&property.name)?;
                let not_a = |kind: &str| {
                    syntax(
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
                                    syntax(
                                        at(),
                                        format!("face {i}: {} is not a vertex index", quote(token)),
                                    )
                                })?;
                                out.push_index(index as f64, i, at)?;
                            } else {
                                parse_f64(token).ok_or_else(|| {
                                    syntax(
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
                return Err(syntax(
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
mod tests {
    use super::*;
    use crate::engine::shapes::SplitMix64;
    use crate::formats::test_support::mutate;

    const LIMITS: ReadLimits = ReadLimits {
        max_vertices: 50_000_000,
        max_triangles: 100_000_000,
    };

    fn read(bytes: &[u8]) -> Result<ReadMesh, ReadError> {
        read_ply(bytes, &LIMITS)
    }

    fn kind_and_location(result: Result<ReadMesh, ReadError>) -> (ReadErrorKind, Option<Location>) {
        let e = result.unwrap_err();
        (e.kind, e.location)
    }

    const SQUARE: [[f64; 3]; 4] = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];

    const ASCII_SQUARE: &str = "ply\nformat ascii 1.0\ncomment made by hand\n\
        element vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
        element face 2\nproperty list uchar int vertex_indices\nend_header\n\
        0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n3 0 2 3\n";

    #[test]
    fn ascii_triangles() {
        let mesh = read(ASCII_SQUARE.as_bytes()).unwrap();
        assert_eq!(mesh.positions, SQUARE.to_vec());
        assert_eq!(mesh.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn ascii_quads_extra_properties_other_elements_crlf() {
        let text = "ply\r\nformat ascii 1.0\r\nobj_info generated\r\n\
            element vertex 5\r\nproperty double x\r\nproperty uchar red\r\nproperty double y\r\n\
            property double z\r\nproperty list uchar float uv\r\n\
            element edge 1\r\nproperty int vertex1\r\nproperty int vertex2\r\n\
            element face 2\r\nproperty uchar flags\r\nproperty list uint8 uint32 vertex_index\r\n\
            end_header\r\n\
            0 255 0 0 2 0.5 .5\r\n1 0 0 0 0\r\n\r\n2 1 1 0 1 1.\r\n1 3 2 0 0\r\n0 9 1 0 0\r\n\
            0 1\r\n7 4 0 1 2 3\r\n0 5 4 3 2 1 0";
        let mesh = read(text.as_bytes()).unwrap();
        assert_eq!(mesh.positions[2], [2.0, 1.0, 0.0]);
        assert_eq!(mesh.positions[4], [0.0, 1.0, 0.0]);
        assert_eq!(
            mesh.triangles,
            vec![[0, 1, 2], [0, 2, 3], [4, 3, 2], [4, 2, 1], [4, 1, 0]]
        );
    }

    /// A binary PLY: `header` (without `ply`, `format` and `end_header`) and a payload.
    fn binary(big: bool, header: &str, payload: &[u8]) -> Vec<u8> {
        let encoding = if big {
            "binary_big_endian"
        } else {
            "binary_little_endian"
        };
        let mut out = format!("ply\nformat {encoding} 1.0\n{header}end_header\n").into_bytes();
        out.extend_from_slice(payload);
        out
    }

    /// Little-endian payload builder.
    #[derive(Default)]
    struct Payload(Vec<u8>, bool);

    impl Payload {
        fn big() -> Self {
            Self(Vec::new(), true)
        }
        fn f32(mut self, x: f32) -> Self {
            let b = if self.1 {
                x.to_be_bytes()
            } else {
                x.to_le_bytes()
            };
            self.0.extend_from_slice(&b);
            self
        }
        fn f64(mut self, x: f64) -> Self {
            let b = if self.1 {
                x.to_be_bytes()
            } else {
                x.to_le_bytes()
            };
            self.0.extend_from_slice(&b);
            self
        }
        fn i32(mut self, x: i32) -> Self {
            let b = if self.1 {
                x.to_be_bytes()
            } else {
                x.to_le_bytes()
            };
            self.0.extend_from_slice(&b);
            self
        }
        fn i16(mut self, x: i16) -> Self {
            let b = if self.1 {
                x.to_be_bytes()
            } else {
                x.to_le_bytes()
            };
            self.0.extend_from_slice(&b);
            self
        }
        fn u8(mut self, x: u8) -> Self {
            self.0.push(x);
            self
        }
    }

    const FLOAT_HEADER: &str = "element vertex 4\nproperty float x\nproperty float y\n\
        property float z\nelement face 1\nproperty list uchar int vertex_indices\n";

    fn float_square(big: bool) -> Vec<u8> {
        let mut p = if big {
            Payload::big()
        } else {
            Payload::default()
        };
        for v in SQUARE {
            p = p.f32(v[0] as f32).f32(v[1] as f32).f32(v[2] as f32);
        }
        p = p.u8(4).i32(0).i32(1).i32(2).i32(3);
        binary(big, FLOAT_HEADER, &p.0)
    }

    #[test]
    fn binary_little_endian_float_quad() {
        let mesh = read(&float_square(false)).unwrap();
        assert_eq!(mesh.positions, SQUARE.to_vec());
        assert_eq!(mesh.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn binary_big_endian_float_quad() {
        let mesh = read(&float_square(true)).unwrap();
        assert_eq!(mesh.positions, SQUARE.to_vec());
        assert_eq!(mesh.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn binary_big_endian_double_with_other_elements() {
        // Face element first, an extra vertex property, an unknown element with a list.
        let header = "element face 2\nproperty list uchar int vertex_indices\nproperty uchar flags\n\
            element vertex 4\nproperty double x\nproperty double y\nproperty double z\n\
            property list uchar float weights\nelement misc 2\nproperty list int short data\n";
        let mut p = Payload::big()
            .u8(3)
            .i32(0)
            .i32(1)
            .i32(2)
            .u8(7)
            .u8(3)
            .i32(0)
            .i32(2)
            .i32(3)
            .u8(0);
        for (k, v) in SQUARE.iter().enumerate() {
            p = p.f64(v[0] + 0.25).f64(v[1]).f64(v[2] - 1e-300).u8(k as u8);
            for w in 0..k {
                p = p.f32(w as f32);
            }
        }
        p = p.i32(2).i16(-1).i16(5).i32(0);
        let mesh = read(&binary(true, header, &p.0)).unwrap();
        assert_eq!(mesh.positions[1], [1.25, 0.0, -1e-300]);
        assert_eq!(mesh.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn integer_coordinates_and_index_types() {
        let header = "element vertex 3\nproperty short x\nproperty uchar y\nproperty int8 z\n\
            element face 1\nproperty list ushort uchar vertex_indices\n";
        for big in [false, true] {
            let mut p = if big {
                Payload::big()
            } else {
                Payload::default()
            };
            p = p
                .i16(-300)
                .u8(200)
                .u8(0xff)
                .i16(1)
                .u8(0)
                .u8(0)
                .i16(0)
                .u8(1)
                .u8(0);
            p = p.i16(3).u8(2).u8(1).u8(0);
            // ushort count: i16 writes the same bytes for 3.
            let mesh = read(&binary(big, header, &p.0)).unwrap();
            assert_eq!(mesh.positions[0], [-300.0, 200.0, -1.0]);
            assert_eq!(mesh.triangles, vec![[2, 1, 0]]);
        }
    }

    /// ply-rs-bw's writer produces the same mesh in all three encodings, and we read them all.
    #[test]
    fn reads_what_ply_rs_bw_writes() {
        use ply_rs_bw::ply::{
            Addable, DefaultElement, ElementDef, Encoding as E, Ply, Property as P, PropertyDef,
            PropertyType as T, ScalarType as S,
        };
        for encoding in [E::Ascii, E::BinaryLittleEndian, E::BinaryBigEndian] {
            let mut ply = Ply::<DefaultElement>::new();
            ply.header.encoding = encoding;
            let mut vertex = ElementDef::new("vertex".into());
            for name in ["x", "y", "z"] {
                vertex
                    .properties
                    .add(PropertyDef::new(name.into(), T::Scalar(S::Double)));
            }
            vertex
                .properties
                .add(PropertyDef::new("red".into(), T::Scalar(S::UChar)));
            ply.header.elements.add(vertex);
            let mut face = ElementDef::new("face".into());
            face.properties.add(PropertyDef::new(
                "vertex_indices".into(),
                T::List(S::UChar, S::UInt),
            ));
            ply.header.elements.add(face);
            let vertices = SQUARE
                .iter()
                .map(|v| {
                    let mut e = DefaultElement::new();
                    e.insert("x".into(), P::Double(v[0] / 3.0));
                    e.insert("y".into(), P::Double(v[1]));
                    e.insert("z".into(), P::Double(v[2]));
                    e.insert("red".into(), P::UChar(9));
                    e
                })
                .collect();
            let mut f = DefaultElement::new();
            f.insert("vertex_indices".into(), P::ListUInt(vec![3, 2, 1, 0]));
            ply.payload.insert("vertex".into(), vertices);
            ply.payload.insert("face".into(), vec![f]);
            let mut bytes = Vec::new();
            ply_rs_bw::writer::Writer::new()
                .write_ply(&mut bytes, &mut ply)
                .unwrap();
            let mesh = read(&bytes).unwrap();
            assert_eq!(mesh.positions[1], [1.0 / 3.0, 0.0, 0.0], "{encoding:?}");
            assert_eq!(mesh.triangles, vec![[3, 2, 1], [3, 1, 0]], "{encoding:?}");
        }
    }

    #[test]
    fn non_finite_coordinates() {
        let mut bytes = float_square(false);
        let at = bytes.len() - 17 - 12 + 4; // vertex 3, y
        bytes[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
        let e = read(&bytes).unwrap_err();
        assert_eq!(e.kind, ReadErrorKind::NonFinite);
        assert_eq!(e.location, Some(Location::Element("vertex", 3)));
        assert_eq!(e.message, "vertex 3 has a non-finite coordinate (y = NaN)");

        for bad in ["nan", "inf", "-infinity", "1e999"] {
            let text = ASCII_SQUARE.replace("1 1 0\n", &format!("1 {bad} 0\n"));
            let (kind, location) = kind_and_location(read(text.as_bytes()));
            assert_eq!(kind, ReadErrorKind::NonFinite, "{bad}");
            assert_eq!(location, Some(Location::Line(13)), "{bad}");
        }
    }

    #[test]
    fn index_out_of_range() {
        let mut bytes = float_square(false);
        let n = bytes.len();
        bytes[n - 4..].copy_from_slice(&99i32.to_le_bytes());
        let e = read(&bytes).unwrap_err();
        assert_eq!(e.kind, ReadErrorKind::IndexOutOfRange);
        assert_eq!(e.location, Some(Location::Element("face", 0)));
        assert_eq!(
            e.message,
            "face 0 refers to vertex 99 but the file declares 4 vertices"
        );
        bytes[n - 4..].copy_from_slice(&(-1i32).to_le_bytes());
        assert_eq!(
            read(&bytes).unwrap_err().kind,
            ReadErrorKind::IndexOutOfRange
        );

        let text = ASCII_SQUARE.replace("3 0 2 3\n", "3 0 2 4\n");
        let e = read(text.as_bytes()).unwrap_err();
        assert_eq!(e.kind, ReadErrorKind::IndexOutOfRange);
        assert_eq!(e.location, Some(Location::Line(16)));
        assert_eq!(
            e.message,
            "face 1 refers to vertex 4 but the file declares 4 vertices"
        );
    }

    #[test]
    fn repeated_vertex_and_short_faces() {
        let text = ASCII_SQUARE.replace("3 0 2 3\n", "4 0 2 3 2\n");
        let e = read(text.as_bytes()).unwrap_err();
        assert_eq!(
            (e.kind, e.location),
            (ReadErrorKind::RepeatedVertex, Some(Location::Line(16)))
        );
        assert_eq!(e.message, "face 1 uses vertex 2 more than once");

        let text = ASCII_SQUARE.replace("3 0 2 3\n", "2 0 2\n");
        let e = read(text.as_bytes()).unwrap_err();
        assert_eq!(
            (e.kind, e.location),
            (ReadErrorKind::Syntax, Some(Location::Line(16)))
        );
        assert_eq!(e.message, "face 1 has 2 vertices; at least 3 are needed");

        let mut bytes = float_square(true);
        let n = bytes.len();
        bytes[n - 17] = 2;
        let e = read(&bytes[..n - 8]).unwrap_err();
        assert_eq!(
            (e.kind, e.location),
            (ReadErrorKind::Syntax, Some(Location::Element("face", 0)))
        );
    }

    #[test]
    fn truncated_input() {
        let bytes = float_square(false);
        for cut in [1, 5, 17, 20, 40] {
            let short = &bytes[..bytes.len() - cut];
            let e = read(short).unwrap_err();
            assert_eq!(e.kind, ReadErrorKind::Syntax);
            assert_eq!(e.location, Some(Location::Offset(short.len() as u64)));
            let expect = if cut <= 17 {
                "face record 0"
            } else {
                "vertex record"
            };
            assert!(e.message.contains(expect), "{}", e.message);
        }
        let text = ASCII_SQUARE.replace("3 0 2 3\n", "");
        let e = read(text.as_bytes()).unwrap_err();
        assert_eq!(
            (e.kind, e.location),
            (ReadErrorKind::Syntax, Some(Location::Line(15)))
        );
        assert!(e.message.contains("ends before face 1"), "{}", e.message);
        let text = ASCII_SQUARE.replace("3 0 2 3\n", "3 0 2\n");
        assert!(
            read(text.as_bytes())
                .unwrap_err()
                .message
                .contains("ends before")
        );
    }

    #[test]
    fn header_errors() {
        let cases: [(&str, usize); 9] = [
            ("plyx\nformat ascii 1.0\nend_header\n", 1),
            ("ply\nformat ascii 1.0\nelement vertex 3\n", 4),
            (
                "ply\nformat ascii 1.0\nelement vertex 3\nproperty float128 x\nend_header\n",
                4,
            ),
            ("ply\nformat ascii 1.0\nproperty float x\nend_header\n", 3),
            (
                "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float x\nend_header\n",
                5,
            ),
            (
                "ply\nformat ascii 1.0\nelement v 1\nelement v 2\nend_header\n",
                4,
            ),
            ("ply\nelement vertex 1\nend_header\n", 3),
            ("ply\nformat ascii 1.0\nelement vertex -1\nend_header\n", 3),
            ("ply\nformat text 1.0\nend_header\n", 2),
        ];
        for (text, line) in cases {
            let (kind, location) = kind_and_location(read(text.as_bytes()));
            assert_eq!(
                (kind, location),
                (ReadErrorKind::Syntax, Some(Location::Line(line))),
                "{text:?}"
            );
        }
        let e = read(b"ply\nformat ascii 2.0\nend_header\n").unwrap_err();
        assert_eq!(e.kind, ReadErrorKind::Unsupported);
        // A 2D vertex element, a list count of float type, non-integer face indices.
        let text = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n";
        assert_eq!(
            read(text.as_bytes()).unwrap_err().kind,
            ReadErrorKind::Unsupported
        );
        let text = ASCII_SQUARE.replace("list uchar int", "list float int");
        assert_eq!(
            kind_and_location(read(text.as_bytes())).1,
            Some(Location::Line(9))
        );
        let text = ASCII_SQUARE.replace("list uchar int", "list uchar float");
        assert_eq!(
            kind_and_location(read(text.as_bytes())).1,
            Some(Location::Line(8))
        );
        let text = ASCII_SQUARE.replace("vertex_indices", "corners");
        assert_eq!(
            read(text.as_bytes()).unwrap_err().kind,
            ReadErrorKind::Syntax
        );
    }

    #[test]
    fn ascii_value_errors() {
        let cases = [
            ("1 1 0\n", "1 1\n", 13, "vertex 2 ends before property `z`"),
            (
                "1 1 0\n",
                "1 1 0 7\n",
                13,
                "vertex 2 has more values than its 3 properties declare",
            ),
            (
                "1 1 0\n",
                "1 one 0\n",
                13,
                "vertex 2: `one` is not a number (property `y`)",
            ),
            (
                "3 0 2 3\n",
                "3 0 2.5 3\n",
                16,
                "face 1: `2.5` is not a vertex index",
            ),
            (
                "3 0 2 3\n",
                "-3 0 2 3\n",
                16,
                "face 1: `-3` is not a list length (property `vertex_indices`)",
            ),
        ];
        for (from, to, line, message) in cases {
            let text = ASCII_SQUARE.replace(from, to);
            let e = read(text.as_bytes()).unwrap_err();
            assert_eq!(
                (e.kind, e.location),
                (ReadErrorKind::Syntax, Some(Location::Line(line))),
                "{to:?}"
            );
            assert_eq!(e.message, message);
        }
    }

    #[test]
    fn empty_files() {
        let header = "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n\
            property float z\nend_header\n";
        assert_eq!(
            read(header.as_bytes()).unwrap_err().kind,
            ReadErrorKind::Empty
        );
        let text = ASCII_SQUARE
            .replace("element face 2", "element face 0")
            .replace("3 0 1 2\n3 0 2 3\n", "");
        let e = read(text.as_bytes()).unwrap_err();
        assert_eq!(e.kind, ReadErrorKind::Empty);
        assert_eq!(e.message, "the `face` element has no records");
        let text = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
            property float z\nend_header\n0 0 0\n";
        assert_eq!(
            read(text.as_bytes()).unwrap_err().message,
            "the file has no `face` element"
        );
    }

    #[test]
    fn limits() {
        let bytes = ASCII_SQUARE.replace("3 0 1 2\n3 0 2 3\n", "4 0 1 2 3\n3 0 1 2\n");
        let bytes = bytes.as_bytes();
        let exact = ReadLimits {
            max_vertices: 4,
            max_triangles: 3,
        };
        assert_eq!(read_ply(bytes, &exact).unwrap().triangles.len(), 3);
        let few_vertices = ReadLimits {
            max_vertices: 3,
            ..exact
        };
        let e = read_ply(bytes, &few_vertices).unwrap_err();
        assert_eq!(e.kind, ReadErrorKind::TooLarge { limit: 3 });
        assert_eq!(e.location, Some(Location::Line(4)));
        let few_triangles = ReadLimits {
            max_triangles: 2,
            ..exact
        };
        let e = read_ply(bytes, &few_triangles).unwrap_err();
        assert_eq!(e.kind, ReadErrorKind::TooLarge { limit: 2 });
        assert_eq!(e.location, Some(Location::Line(16)));
        let one_face = ReadLimits {
            max_triangles: 1,
            ..exact
        };
        let e = read_ply(bytes, &one_face).unwrap_err();
        assert_eq!(e.kind, ReadErrorKind::TooLarge { limit: 1 });
        assert_eq!(e.location, Some(Location::Line(8)));
    }

    #[test]
    fn huge_declared_counts_allocate_nothing() {
        let unlimited = ReadLimits {
            max_vertices: usize::MAX,
            max_triangles: usize::MAX,
        };
        for big in [false, true] {
            let header = "element vertex 4294967295\nproperty double x\nproperty double y\n\
                property double z\nelement face 4294967295\nproperty list uint uint vertex_indices\n\
                element junk 18446744073709551615\nproperty list uint double data\n";
            let bytes = binary(big, header, &[0; 100]);
            let e = read_ply(&bytes, &unlimited).unwrap_err();
            assert_eq!(e.kind, ReadErrorKind::Syntax);
            assert_eq!(e.location, Some(Location::Offset(bytes.len() as u64)));
            // A huge list length in a skipped element.
            let header = "element junk 1\nproperty list uint double data\n";
            let bytes = binary(big, header, &[0xff; 8]);
            assert_eq!(
                read_ply(&bytes, &unlimited).unwrap_err().location,
                Some(Location::Offset(bytes.len() as u64))
            );
        }
        let text = "ply\nformat ascii 1.0\nelement vertex 4294967295\nproperty float x\n\
            property float y\nproperty float z\nend_header\n0 0 0\n";
        assert_eq!(
            read_ply(text.as_bytes(), &unlimited).unwrap_err().location,
            Some(Location::Line(8))
        );
        let text = text.replace("4294967295", "18446744073709551615");
        let e = read(text.as_bytes()).unwrap_err();
        assert_eq!(e.kind, ReadErrorKind::TooLarge { limit: 50_000_000 });
    }

    /// A valid 1-triangle ASCII PLY with `extra` inserted before `end_header`.
    fn with_header_lines(extra: &str) -> Vec<u8> {
        format!(
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
             property float z\n{extra}element face 1\nproperty list uchar int vertex_indices\n\
             end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"
        )
        .into_bytes()
    }

    /// Headers of many elements or properties are refused at the limit, naming it and the
    /// line (100,000 empty elements took 26 s when repeats were found by a scan); headers
    /// just inside the limits are read.
    #[test]
    fn header_length_is_bounded() {
        let elements: String = (0..100_000).map(|i| format!("element e{i} 0\n")).collect();
        let e = read(&with_header_lines(&elements)).unwrap_err();
        assert_eq!(
            (e.kind, e.location),
            (
                ReadErrorKind::TooLarge {
                    limit: MAX_HEADER_LINES
                },
                Some(Location::Line(MAX_HEADER_LINES + 1))
            ),
            "{e}"
        );
        assert!(e.message.contains("4096 lines"), "{e}");
        // 50,000 properties of one element: at about 20 bytes a line, the byte limit comes
        // first.
        let properties: String = (0..50_000)
            .map(|i| format!("property float p{i}\n"))
            .collect();
        let e = read(&with_header_lines(&format!(
            "element extra 0\n{properties}"
        )))
        .unwrap_err();
        assert_eq!(
            e.kind,
            ReadErrorKind::TooLarge {
                limit: MAX_HEADER_BYTES
            },
            "{e}"
        );
        assert!(
            matches!(e.location, Some(Location::Line(l)) if l > 3000),
            "{e}"
        );
        // Few lines but long ones: the byte limit, at the line that crosses it.
        let long = format!("comment {}\n", "x".repeat(MAX_HEADER_BYTES));
        let e = read(&with_header_lines(&long)).unwrap_err();
        assert_eq!(
            (e.kind, e.location),
            (
                ReadErrorKind::TooLarge {
                    limit: MAX_HEADER_BYTES
                },
                Some(Location::Line(7))
            ),
            "{e}"
        );
        // Just inside: 4080 elements (4090 lines, about 60 KB), or 2000 properties of one.
        let inside: String = (0..4080).map(|i| format!("element e{i} 0\n")).collect();
        assert_eq!(
            read(&with_header_lines(&inside)).unwrap().triangles.len(),
            1
        );
        let inside: String = (0..2000)
            .map(|i| format!("property float p{i}\n"))
            .collect();
        let inside = format!("element extra 0\n{inside}");
        assert_eq!(
            read(&with_header_lines(&inside)).unwrap().triangles.len(),
            1
        );
        // Repeats are still found, through the sets.
        let e = read(&with_header_lines(
            "element e 0\nproperty float a\nproperty float a\n",
        ))
        .unwrap_err();
        assert_eq!(
            (e.kind, e.location),
            (ReadErrorKind::Syntax, Some(Location::Line(9)))
        );
        // The same property name in two elements is fine.
        assert!(read(&with_header_lines("element e 0\nproperty float x\n")).is_ok());
    }

    #[test]
    fn elements_without_properties_take_no_bytes() {
        let header = format!("element nothing 18446744073709551615\n{FLOAT_HEADER}");
        let square = float_square(false);
        let payload = &square[square.len() - 65..];
        assert_eq!(
            read(&binary(false, &header, payload))
                .unwrap()
                .triangles
                .len(),
            2
        );
        let text = ASCII_SQUARE.replace(
            "element vertex 4",
            "element nothing 18446744073709551615\nelement vertex 4",
        );
        assert_eq!(read(text.as_bytes()).unwrap().triangles.len(), 2);
    }

    /// Timing on a generated binary PLY of 1M vertices and 2M triangles.
    /// Run with `cargo test --release --lib formats::ply -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn time_large_binary() {
        let side = 1000usize;
        let n = side * side;
        let header = format!(
            "element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n\
             property float nx\nproperty float ny\nproperty float nz\n\
             element face {}\nproperty list uchar int vertex_indices\n",
            2 * (side - 1) * (side - 1)
        );
        let mut p = Vec::with_capacity(n * 24 + 2 * n * 13);
        for i in 0..n {
            for c in [(i % side) as f32, (i / side) as f32, 0.5, 0.0, 0.0, 1.0] {
                p.extend_from_slice(&c.to_le_bytes());
            }
        }
        for r in 0..side - 1 {
            for c in 0..side - 1 {
                let a = (r * side + c) as i32;
                let s = side as i32;
                for tri in [[a, a + 1, a + s + 1], [a, a + s + 1, a + s]] {
                    p.push(3);
                    for v in tri {
                        p.extend_from_slice(&v.to_le_bytes());
                    }
                }
            }
        }
        let bytes = binary(false, &header, &p);
        let start = std::time::Instant::now();
        let mesh = read(&bytes).unwrap();
        eprintln!(
            "{} MB, {} vertices, {} triangles: {:?}",
            bytes.len() >> 20,
            mesh.positions.len(),
            mesh.triangles.len(),
            start.elapsed()
        );
    }

    #[test]
    fn mutated_bytes_never_panic() {
        let mut rng = SplitMix64::new(0x9e37_79b9_7f4a_7c15);
        let limits = ReadLimits {
            max_vertices: 1000,
            max_triangles: 1000,
        };
        let header = "element face 2\nproperty list uchar int vertex_indices\nproperty uchar flags\n\
            element vertex 4\nproperty double x\nproperty double y\nproperty double z\n\
            property list uchar float weights\n";
        let mut p = Payload::default();
        p = p
            .u8(3)
            .i32(0)
            .i32(1)
            .i32(2)
            .u8(7)
            .u8(3)
            .i32(0)
            .i32(2)
            .i32(3)
            .u8(0);
        for v in SQUARE {
            p = p.f64(v[0]).f64(v[1]).f64(v[2]).u8(1).f32(0.5);
        }
        let seeds = [
            ASCII_SQUARE.as_bytes().to_vec(),
            float_square(false),
            float_square(true),
            binary(false, header, &p.0),
        ];
        let alphabet = b" \n\r-.0123456789eanfxyz\x00\x01\x03\x04\x7f\x80\xff";
        for round in 0..2000 {
            let mut bytes = seeds[round % seeds.len()].clone();
            mutate(&mut bytes, &mut rng, alphabet);
            if let Ok(mesh) = read_ply(&bytes, &limits) {
                let n = mesh.positions.len() as u32;
                assert!(mesh.triangles.iter().flatten().all(|&i| i < n));
            }
        }
    }
}
