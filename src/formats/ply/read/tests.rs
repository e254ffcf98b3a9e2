use super::*;
use crate::formats::test_support::{
    Cap, assert_indices_in_range, assert_too_large, read_limits, read_mutations,
};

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
    /// Appends `x` in the payload's byte order.
    fn put(mut self, le: &[u8], be: &[u8]) -> Self {
        self.0.extend_from_slice(if self.1 { be } else { le });
        self
    }
    fn f32(self, x: f32) -> Self {
        self.put(&x.to_le_bytes(), &x.to_be_bytes())
    }
    fn f64(self, x: f64) -> Self {
        self.put(&x.to_le_bytes(), &x.to_be_bytes())
    }
    fn i32(self, x: i32) -> Self {
        self.put(&x.to_le_bytes(), &x.to_be_bytes())
    }
    fn i16(self, x: i16) -> Self {
        self.put(&x.to_le_bytes(), &x.to_be_bytes())
    }
    fn u8(mut self, x: u8) -> Self {
        self.0.push(x);
        self
    }
    /// The square's faces `[0, 1, 2]` and `[0, 2, 3]` as `list uchar int` records, each
    /// followed by a `uchar` flag (7, then 0).
    fn flagged_square_faces(self) -> Self {
        self.u8(3)
            .i32(0)
            .i32(1)
            .i32(2)
            .u8(7)
            .u8(3)
            .i32(0)
            .i32(2)
            .i32(3)
            .u8(0)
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
    let mut p = Payload::big().flagged_square_faces();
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
    for (face, kind, message) in [
        (
            "4 0 2 3 2\n",
            ReadErrorKind::RepeatedVertex,
            "face 1 uses vertex 2 more than once",
        ),
        (
            "2 0 2\n",
            ReadErrorKind::Syntax,
            "face 1 has 2 vertices; at least 3 are needed",
        ),
    ] {
        let text = ASCII_SQUARE.replace("3 0 2 3\n", face);
        let e = read(text.as_bytes()).unwrap_err();
        assert_eq!(
            (e.kind, e.location),
            (kind, Some(Location::Line(16))),
            "{face:?}"
        );
        assert_eq!(e.message, message);
    }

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
    assert_too_large(
        |limits| read_ply(bytes, limits),
        exact,
        &[
            (Cap::Vertices(3), Location::Line(4)),
            (Cap::Triangles(2), Location::Line(16)),
            (Cap::Triangles(1), Location::Line(8)),
        ],
    );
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
    let limits = read_limits(1000, 1000);
    let header = "element face 2\nproperty list uchar int vertex_indices\nproperty uchar flags\n\
        element vertex 4\nproperty double x\nproperty double y\nproperty double z\n\
        property list uchar float weights\n";
    let mut p = Payload::default().flagged_square_faces();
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
    read_mutations(0x9e37_79b9_7f4a_7c15, &seeds, alphabet, |bytes| {
        if let Ok(mesh) = read_ply(bytes, &limits) {
            assert_indices_in_range(&mesh);
        }
    });
}
