use super::*;
use crate::formats::ReadLimits;
use crate::formats::ply::read_ply;

/// The header of the test file, after `format`: comments, `obj_info`, a `material` element
/// (with a list) before the vertices, vertex normals, colours and a confidence, a face flag
/// and an `edge` element after the faces.
const HEADER: &str = "comment made by hand\nobj_info generator: a test\n\
    element material 1\nproperty uchar red\nproperty list uchar float weights\n\
    element vertex 4\nproperty float x\nproperty float y\nproperty double z\n\
    property float nx\nproperty float ny\nproperty float nz\n\
    property uchar red\nproperty uchar green\nproperty uchar blue\nproperty double confidence\n\
    element face 2\nproperty list uchar int vertex_indices\nproperty uchar flags\n\
    element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n";

/// The values of every record in file order, as `(type, value)`; the vertices of the unit
/// square (wound counter-clockwise seen from +z) at `positions` with `normals`.
fn records(positions: &[[f64; 3]; 4], normals: &[[f64; 3]; 4]) -> Vec<Vec<(&'static str, f64)>> {
    let mut out = vec![vec![
        ("uchar", 255.0),
        ("uchar", 2.0),
        ("float", 0.5),
        ("float", 0.25),
    ]];
    let colours = [
        [255.0, 0.0, 0.0],
        [0.0, 255.0, 0.0],
        [0.0, 0.0, 255.0],
        [9.0; 3],
    ];
    for v in 0..4 {
        let [x, y, z] = positions[v];
        let [nx, ny, nz] = normals[v];
        let [r, g, b] = colours[v];
        out.push(vec![
            ("float", x),
            ("float", y),
            ("double", z),
            ("float", nx),
            ("float", ny),
            ("float", nz),
            ("uchar", r),
            ("uchar", g),
            ("uchar", b),
            ("double", 1.0 / (v + 1) as f64),
        ]);
    }
    for (face, flag) in [([0.0, 1.0, 2.0], 7.0), ([0.0, 2.0, 3.0], 8.0)] {
        let mut r = vec![("uchar", 3.0)];
        r.extend(face.map(|i| ("int", i)));
        r.push(("uchar", flag));
        out.push(r);
    }
    out.push(vec![("int", 0.0), ("int", 2.0)]);
    out
}

/// The file in `encoding` (`ascii`, `binary_little_endian`, `binary_big_endian`), followed by
/// `trailer` (bytes after the last element).
fn file(encoding: &str, records: &[Vec<(&str, f64)>], trailer: &[u8]) -> Vec<u8> {
    let mut out = format!("ply\nformat {encoding} 1.0\n{HEADER}").into_bytes();
    let big = encoding == "binary_big_endian";
    for record in records {
        if encoding == "ascii" {
            let line: Vec<String> = record.iter().map(|(_, v)| v.to_string()).collect();
            out.extend_from_slice(line.join(" ").as_bytes());
            out.push(b'\n');
            continue;
        }
        for &(ty, v) in record {
            let bytes = match (ty, big) {
                ("uchar", _) => vec![v as u8],
                ("int", false) => (v as i32).to_le_bytes().to_vec(),
                ("int", true) => (v as i32).to_be_bytes().to_vec(),
                ("float", false) => (v as f32).to_le_bytes().to_vec(),
                ("float", true) => (v as f32).to_be_bytes().to_vec(),
                ("double", false) => v.to_le_bytes().to_vec(),
                ("double", true) => v.to_be_bytes().to_vec(),
                _ => unreachable!("{ty}"),
            };
            out.extend_from_slice(&bytes);
        }
    }
    out.extend_from_slice(trailer);
    out
}

const SQUARE: [[f64; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [1.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
];
const DOWN: [[f64; 3]; 4] = [[0.0, 0.0, -1.0]; 4];
const ENCODINGS: [&str; 3] = ["ascii", "binary_little_endian", "binary_big_endian"];

/// New positions: the square scaled and lifted (still flat, so the new normal is exactly +z),
/// with values that `float` cannot hold exactly.
fn lifted() -> [[f64; 3]; 4] {
    SQUARE.map(|p| [p[0] * 0.1, p[1] / 3.0, 0.5 + 1.0 / 3.0])
}

#[test]
fn every_encoding_keeps_every_byte_but_the_positions_and_normals() {
    let new = lifted();
    for encoding in ENCODINGS {
        let trailer: &[u8] = if encoding == "ascii" {
            b""
        } else {
            b"trailing bytes"
        };
        let source = file(encoding, &records(&SQUARE, &DOWN), trailer);
        let mesh = read_ply(&source, &ReadLimits::default()).unwrap();
        let out = rewrite_ply_positions(&source, &new, &mesh.triangles)
            .unwrap_or_else(|e| panic!("{encoding}: {e}"));
        // Positions in their own types (x, y float; z double), normals the new +z.
        let stored = new.map(|p| [f64::from(p[0] as f32), f64::from(p[1] as f32), p[2]]);
        let expected = file(encoding, &records(&stored, &[[0.0, 0.0, 1.0]; 4]), trailer);
        if encoding == "ascii" {
            // f32 values in f32's shortest form, not f64's.
            let text = String::from_utf8(out.clone()).unwrap();
            assert!(
                text.contains("\n0.1 0.33333334 0.8333333333333333 0.0 0.0 1.0 0 0 255 "),
                "{text}"
            );
            assert!(text.starts_with(&format!("ply\nformat ascii 1.0\n{HEADER}255 2 0.5")));
        } else {
            assert_eq!(out, expected, "{encoding}");
        }
        // The reader widens an ASCII token straight to f64: a `float` reads back as the f64
        // nearest its f32 digits.
        let read_as = |x: f64| match encoding {
            "ascii" => (x as f32).to_string().parse().unwrap(),
            _ => x,
        };
        let back = read_ply(&out, &ReadLimits::default()).unwrap();
        assert_eq!(
            back.positions,
            stored
                .map(|p| [read_as(p[0]), read_as(p[1]), p[2]])
                .to_vec(),
            "{encoding}"
        );
        assert_eq!(back.triangles, mesh.triangles, "{encoding}");
    }
}

#[test]
fn ascii_keeps_the_other_tokens_and_lines_as_they_came() {
    // Odd spacing, a CRLF line, a blank line and spelled-out numbers stay as they came.
    let source = format!(
        "ply\r\nformat ascii 1.0\n{HEADER}255   2 0.50 .25\n\
         0 0 0 0 0 -1 255 0 0 1.0\r\n1 0 0 0 0 -1 0 255 0  0.5\n\n1 1 0 0 0 -1 0 0 255 +.3\n\
         0 1 0 0 0 -1 9 9 9 3e-1\n3 0 1 2 7\n3 0 2 3 8\n0    2\n"
    );
    let mesh = read_ply(source.as_bytes(), &ReadLimits::default()).unwrap();
    let out = rewrite_ply_positions(source.as_bytes(), &lifted(), &mesh.triangles).unwrap();
    let out = String::from_utf8(out).unwrap();
    let (before, after): (Vec<&str>, Vec<&str>) =
        (source.split('\n').collect(), out.split('\n').collect());
    assert_eq!(before.len(), after.len());
    let first_vertex = before
        .iter()
        .position(|l| l.starts_with("0 0 0 0 0 -1"))
        .unwrap();
    for (k, (b, a)) in before.iter().zip(&after).enumerate() {
        let vertex = (first_vertex..first_vertex + 5).contains(&k) && !b.is_empty();
        if !vertex {
            assert_eq!(a, b, "line {k}");
            continue;
        }
        let (b_tokens, a_tokens): (Vec<&str>, Vec<&str>) =
            (b.split(' ').collect(), a.split(' ').collect());
        assert_eq!(a_tokens[3..6], ["0.0", "0.0", "1.0"], "line {k}: {a}");
        assert_eq!(a_tokens[6..], b_tokens[6..], "line {k}: {a}");
    }
    assert!(
        out.contains("\n0.1 0.0 0.8333333333333333 0.0 0.0 1.0 0 255 0  0.5\n"),
        "{out}"
    );
    assert!(out.contains("3e-1\n3 0 1 2 7"));
}

/// Two triangles folded 90 degrees along the y axis, the copies of the fold's vertices
/// duplicated: records 0-2 the floor (z = 0), 3-5 the wall (x = 0), 0 and 3, 2 and 4 at the
/// same places. `normals` are the input normals of the six records.
fn fold(normals: [[f64; 3]; 6]) -> (Vec<u8>, Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let positions = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    let mut text = String::from(
        "ply\nformat ascii 1.0\nelement vertex 6\nproperty double x\nproperty double y\n\
         property double z\nproperty double nx\nproperty double ny\nproperty double nz\n\
         element face 2\nproperty list uchar int vertex_indices\nend_header\n",
    );
    for (p, n) in positions.iter().zip(normals) {
        text += &format!("{} {} {} {} {} {}\n", p[0], p[1], p[2], n[0], n[1], n[2]);
    }
    text += "3 0 1 2\n3 3 4 5\n";
    let mesh = read_ply(text.as_bytes(), &ReadLimits::default()).unwrap();
    (text.into_bytes(), mesh.positions, mesh.triangles)
}

fn normals_of(out: &[u8]) -> Vec<[f64; 3]> {
    let text = String::from_utf8(out.to_vec()).unwrap();
    let body = &text[text.find("end_header\n").unwrap() + 11..];
    body.lines()
        .take(6)
        .map(|l| {
            let n: Vec<f64> = l.split(' ').skip(3).map(|x| x.parse().unwrap()).collect();
            [n[0], n[1], n[2]]
        })
        .collect()
}

#[test]
fn copies_share_a_normal_unless_their_input_normals_split_them() {
    let floor = [0.0, 0.0, 1.0];
    let wall = [1.0, 0.0, 0.0];
    // Smooth input normals (the same on both copies): the fold's copies share the average.
    let shared = [0.5f64.sqrt(), 0.0, 0.5f64.sqrt()];
    let (source, positions, triangles) = fold([shared, floor, shared, shared, shared, wall]);
    let out = normals_of(&rewrite_ply_positions(&source, &positions, &triangles).unwrap());
    for v in [0, 2, 3, 4] {
        for c in 0..3 {
            assert!((out[v][c] - shared[c]).abs() < 1e-15, "{v}: {:?}", out[v]);
        }
    }
    assert_eq!(out[1], floor);
    assert_eq!(out[5], wall);
    // Flat-shaded input (each copy its face's normal): each copy keeps its own face's normal.
    let (source, positions, triangles) = fold([floor, floor, floor, wall, wall, wall]);
    let out = normals_of(&rewrite_ply_positions(&source, &positions, &triangles).unwrap());
    assert_eq!(out, vec![floor, floor, floor, wall, wall, wall]);
}

#[test]
fn a_normal_no_face_touches_is_kept() {
    let text = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n\
                property float z\nproperty float nx\nproperty float ny\nproperty float nz\n\
                element face 1\nproperty list uchar int vertex_indices\nend_header\n\
                0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n5 5 5 0.6 0.8 0\n3 0 1 2\n";
    let mesh = read_ply(text.as_bytes(), &ReadLimits::default()).unwrap();
    let out = rewrite_ply_positions(text.as_bytes(), &mesh.positions, &mesh.triangles).unwrap();
    let out = String::from_utf8(out).unwrap();
    assert!(out.ends_with("\n5.0 5.0 5.0 0.6 0.8 0\n3 0 1 2\n"), "{out}");
}

#[test]
fn integer_coordinates_are_rounded_and_checked_against_their_type() {
    let text = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty short x\n\
                property uchar y\nproperty int z\nelement face 1\n\
                property list uchar int vertex_indices\nend_header\n";
    let mut source = text.as_bytes().to_vec();
    for (x, y, z) in [(0i16, 0u8, 0i32), (10, 0, 0), (0, 10, 0)] {
        source.extend_from_slice(&x.to_le_bytes());
        source.push(y);
        source.extend_from_slice(&z.to_le_bytes());
    }
    source.push(3);
    for i in [0i32, 1, 2] {
        source.extend_from_slice(&i.to_le_bytes());
    }
    let triangles = [[0, 1, 2]];
    let new = [[0.4, 0.0, -2.6], [9.5, 1.0, 0.0], [-300.2, 254.9, 7.0]];
    let out = rewrite_ply_positions(&source, &new, &triangles).unwrap();
    let back = read_ply(&out, &ReadLimits::default()).unwrap();
    assert_eq!(
        back.positions,
        vec![[0.0, 0.0, -3.0], [10.0, 1.0, 0.0], [-300.0, 255.0, 7.0]]
    );
    // y is a uchar: -1 and 256 do not fit, and nothing is written.
    for y in [-1.0, 256.0] {
        let bad = [[0.0; 3], [0.0, y, 0.0], [0.0; 3]];
        assert!(matches!(
            rewrite_ply_positions(&source, &bad, &triangles),
            Err(MeshWriteError::BadCoordinate { vertex: 1, .. })
        ));
    }
}

#[test]
fn bad_positions_write_nothing() {
    let source = file("ascii", &records(&SQUARE, &DOWN), b"");
    let triangles = [[0, 1, 2], [0, 2, 3]];
    // A float cannot hold 1e300; a non-finite value and a wrong count are refused too.
    let mut big = SQUARE;
    big[2][0] = 1e300;
    assert!(matches!(
        rewrite_ply_positions(&source, &big, &triangles),
        Err(MeshWriteError::BadCoordinate { vertex: 2, .. })
    ));
    let mut nan = SQUARE;
    nan[3][2] = f64::NAN;
    assert!(matches!(
        rewrite_ply_positions(&source, &nan, &triangles),
        Err(MeshWriteError::BadCoordinate { vertex: 3, .. })
    ));
    assert!(rewrite_ply_positions(&source, &SQUARE[..3], &[[0, 1, 2]]).is_err());
}
