use super::*;
use crate::engine::shapes::SplitMix64;
use crate::formats::test_support::{Cap, assert_too_large, read_edited, read_limits};

fn complex(text: &str) -> Result<JsonComplex, ReadError> {
    read_json_complex(text.as_bytes(), &ReadLimits::default())
}

fn err(text: &str) -> (ReadErrorKind, Option<Location>, String) {
    let e = complex(text).unwrap_err();
    assert_eq!(e.format, MeshFormat::Json);
    (e.kind, e.location, e.message)
}

const SQUARE: &str = r#"{"vertices": [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]],
    "faces": [[0, 1, 2], [0, 2, 3]]}"#;

#[test]
fn numbers_are_read_correctly_rounded() {
    // serde_json's default float parser may be one ulp off on long inputs; the
    // `float_roundtrip` feature makes it exact, so a written mesh reads back bit for bit.
    let c = complex(
        r#"{"vertices": [[123456789.12345679, 0.1, 5e-324], [1, 2, 3], [4, 5, 6]], "faces": [[0, 1, 2]]}"#,
    )
    .unwrap();
    assert_eq!(
        c.coordinates[0].to_bits(),
        123_456_789.123_456_79f64.to_bits()
    );
    assert_eq!(c.coordinates[1].to_bits(), 0.1f64.to_bits());
    assert_eq!(c.coordinates[2].to_bits(), 5e-324f64.to_bits());
}

#[test]
fn triangles_in_r3() {
    let mesh = read_json_mesh(SQUARE.as_bytes(), &ReadLimits::default()).unwrap();
    assert_eq!(mesh.positions[2], [1.0, 1.0, 0.0]);
    assert_eq!(mesh.triangles, vec![[0, 1, 2], [0, 2, 3]]);
}

#[test]
fn any_dimension_polygons_tets_key_order() {
    let c = complex(
        "\u{feff}{\"name\": {\"nested\": [1, 2]}, \"faces\": [[0, 1, 2, 3], [3, 2, 1], [4, 3, 2, 1, 0]],\
         \"vertices\": [[0, 0], [1, 0], [1.5, 1e-3], [0, -1], [2e2, 7.0]]}",
    )
    .unwrap();
    assert_eq!(c.dimension, 2);
    assert_eq!(c.vertex_count(), 5);
    assert_eq!(c.coordinates[4..6], [1.5, 1e-3]);
    assert_eq!(
        c.cells,
        Cells::Triangles(vec![
            [0, 1, 2],
            [0, 2, 3],
            [3, 2, 1],
            [4, 3, 2],
            [4, 2, 1],
            [4, 1, 0]
        ])
    );
    let c = complex(
        r#"{"vertices": [[0,0,0,0,1],[1,0,0,0,1],[0,1,0,0,1],[0,0,1,0,1]], "tets": [[0,1,2,3.0]]}"#,
    )
    .unwrap();
    assert_eq!(c.dimension, 5);
    assert_eq!(c.cells, Cells::Tetrahedra(vec![[0, 1, 2, 3]]));
    let e = read_json_mesh(
        r#"{"vertices": [[0,0],[1,0],[0,1]], "faces": [[0,1,2]]}"#.as_bytes(),
        &ReadLimits::default(),
    )
    .unwrap_err();
    assert_eq!(e.kind, ReadErrorKind::Unsupported);
    assert!(e.message.contains("R^2"), "{}", e.message);
    let tets = r#"{"vertices": [[0,0,0],[1,0,0],[0,1,0],[0,0,1]], "tets": [[0,1,2,3]]}"#;
    let e = read_json_mesh(tets.as_bytes(), &ReadLimits::default()).unwrap_err();
    assert_eq!(e.kind, ReadErrorKind::Unsupported);
    // The split the mesh routes make: R^3 triangles are a mesh, the rest stays a complex.
    let tets = complex(tets).unwrap();
    assert_eq!(tets.clone().into_surface_mesh(), Err(tets));
    let square = complex(SQUARE).unwrap().into_surface_mesh().unwrap();
    assert_eq!(square.positions.len(), 4);
    let flat = complex(r#"{"vertices": [[0,0],[1,0],[0,1]], "faces": [[0,1,2]]}"#).unwrap();
    assert_eq!(flat.clone().into_surface_mesh(), Err(flat));
}

#[test]
fn row_errors_name_the_row() {
    use ReadErrorKind::*;
    let v = |rows: &str| format!(r#"{{"vertices": {rows}, "faces": [[0, 1, 2]]}}"#);
    let f = |rows: &str| format!(r#"{{"vertices": [[0,0,0],[1,0,0],[0,1,0]], "faces": {rows}}}"#);
    let t = |rows: &str| {
        format!(r#"{{"vertices": [[0,0,0],[1,0,0],[0,1,0],[0,0,1]], "tets": {rows}}}"#)
    };
    let cases = [
        (
            v("[[0,0,0],[1,0],[0,1,0]]"),
            Syntax,
            ("vertex", 1),
            "vertex 1 has 2 coordinates but vertex 0 has 3",
        ),
        (
            v("[[0,0,0],[1,0,0,0],[0,1,0]]"),
            Syntax,
            ("vertex", 1),
            "vertex 1 has more than 3 coordinates; vertex 0 has 3",
        ),
        (
            v("[[0],[1,0],[0,1]]"),
            Syntax,
            ("vertex", 0),
            "vertex 0 has 1 coordinates; at least 2 are needed",
        ),
        (
            v("[[0,0,0],[1,0,0],[0,1e999,0]]"),
            NonFinite,
            ("vertex", 2),
            "vertex 2 has a coordinate beyond the range of f64 (line 1, column 38)",
        ),
        (
            v("[[0,0,0],[1,\"x\",0],[0,1,0]]"),
            Syntax,
            ("vertex", 1),
            "vertex 1: invalid type: string \"x\", expected a number (line 1, column 28)",
        ),
        (
            v("[[0,0,0],null,[0,1,0]]"),
            Syntax,
            ("vertex", 1),
            "vertex 1: invalid type: null, expected an array of coordinates (line 1, column 26)",
        ),
        (
            f("[[0,1,2],[0,1]]"),
            Syntax,
            ("face", 1),
            "face 1 has 2 vertices; at least 3 are needed",
        ),
        (
            f("[[0,1,2],[0,1,-1]]"),
            Syntax,
            ("face", 1),
            "face 1: index -1 is negative (line 1, column 65)",
        ),
        (
            f("[[0,1,2],[0,1,1.5]]"),
            Syntax,
            ("face", 1),
            "face 1: index 1.5 is not a non-negative integer (line 1, column 66)",
        ),
        (
            f("[[0,1,2],[0,1,true]]"),
            Syntax,
            ("face", 1),
            "face 1: invalid type: boolean `true`, expected a vertex index (a non-negative integer) (line 1, column 67)",
        ),
        (
            f("[[0,1,2],[0,1,2,1]]"),
            RepeatedVertex,
            ("face", 1),
            "face 1 uses vertex 1 more than once",
        ),
        (
            f("[[0,1,2],[0,1,3]]"),
            IndexOutOfRange,
            ("face", 1),
            "face 1 refers to vertex 3 but the file declares 3 vertices",
        ),
        (
            t("[[0,1,2,3],[0,1,2]]"),
            Syntax,
            ("tet", 1),
            "tet 1 has 3 vertices; a tetrahedron has 4",
        ),
        (
            t("[[0,1,2,3],[0,1,2,0]]"),
            RepeatedVertex,
            ("tet", 1),
            "tet 1 uses vertex 0 more than once",
        ),
        (
            t("[[0,1,2,3],[0,1,2,4]]"),
            IndexOutOfRange,
            ("tet", 1),
            "tet 1 refers to vertex 4 but the file declares 4 vertices",
        ),
    ];
    let mut wrong = Vec::new();
    for (text, kind, (what, i), message) in cases {
        let got = err(&text);
        if got != (kind, Some(Location::Element(what, i)), message.to_string()) {
            wrong.push(format!("{text}\n  got {got:?}"));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

#[test]
fn cells_before_vertices_are_checked_at_the_end() {
    let text = r#"{"faces": [[0,1,2],[0,1,2,3,4],[4,1,0],[0,9,1]],
        "vertices": [[0,0,0],[1,0,0],[0,1,0],[1,1,0],[2,2,0]]}"#;
    assert_eq!(
        err(text),
        (
            ReadErrorKind::IndexOutOfRange,
            Some(Location::Element("face", 3)),
            "face 3 refers to vertex 9 but the file declares 5 vertices".into()
        )
    );
    let text = r#"{"tets": [[0,1,2,3],[0,1,2,7]], "vertices": [[0,0,0],[1,0,0],[0,1,0],[0,0,1]]}"#;
    assert_eq!(err(text).1, Some(Location::Element("tet", 1)));
    // Beyond u32 fails right away, even before the vertices are known.
    let text = r#"{"faces": [[0,1,4294967296]], "vertices": [[0,0,0]]}"#;
    assert_eq!(
        err(text),
        (
            ReadErrorKind::IndexOutOfRange,
            Some(Location::Element("face", 0)),
            "face 0 refers to vertex 4294967296, beyond the largest possible index".into()
        )
    );
    assert_eq!(face_row_of(&[(1, 2, 1), (4, 3, 3)], 0), 0);
    assert_eq!(face_row_of(&[(1, 2, 1), (4, 3, 3)], 2), 1);
    assert_eq!(face_row_of(&[(1, 2, 1), (4, 3, 3)], 3), 2);
    assert_eq!(face_row_of(&[(1, 2, 1), (4, 3, 3)], 6), 3);
    assert_eq!(face_row_of(&[(1, 2, 1), (4, 3, 3)], 7), 4);
}

#[test]
fn document_errors() {
    use ReadErrorKind::*;
    let cases: [(&str, ReadErrorKind, Option<Location>); 11] = [
        (
            r#"{"vertices": [[0,0,0],[1,0,0],[0,1,0]], "faces": [[0,1,2]"#,
            Syntax,
            Some(Location::Line(1)),
        ),
        (
            "{\"vertices\": [[0,0,0],[1,0,0],[0,1,0]],\n \"faces\": [[0,1,2]]} x",
            Syntax,
            Some(Location::Line(2)),
        ),
        ("[1, 2]", Syntax, Some(Location::Line(1))),
        ("", Syntax, Some(Location::Line(1))),
        (
            r#"{"vertices": [[0,0,0]], "faces": [], "tets": []}"#,
            Syntax,
            Some(Location::Line(1)),
        ),
        (
            r#"{"vertices": [], "vertices": [], "faces": []}"#,
            Syntax,
            Some(Location::Line(1)),
        ),
        (
            r#"{"vertices": 3, "faces": []}"#,
            Syntax,
            Some(Location::Line(1)),
        ),
        (r#"{"vertices": [[0,0,0]]}"#, Syntax, None),
        (r#"{"faces": [[0,1,2]]}"#, Syntax, None),
        (r#"{"vertices": [], "faces": []}"#, Empty, None),
        (r#"{"vertices": [[0,0,0]], "faces": []}"#, Empty, None),
    ];
    for (text, kind, location) in cases {
        let (k, l, _) = err(text);
        assert_eq!((k, l), (kind, location), "{text}");
    }
    let (_, _, message) =
        err("{\"vertices\": [[0,0,0],[1,0,0],[0,1,0]],\n \"faces\": [[0,1,2]]} x");
    assert_eq!(message, "trailing characters (column 22)");
}

#[test]
fn limits() {
    let text = r#"{"vertices": [[0,0,0],[1,0,0],[1,1,0],[0,1,0]], "faces": [[0,1,2,3],[0,1,2]]}"#;
    let exact = ReadLimits {
        max_vertices: 4,
        max_triangles: 3,
    };
    assert!(read_json_complex(text.as_bytes(), &exact).is_ok());
    assert_too_large(
        |limits| read_json_complex(text.as_bytes(), limits),
        exact,
        &[
            (Cap::Vertices(3), Location::Element("vertex", 3)),
            (Cap::Triangles(2), Location::Element("face", 1)),
        ],
    );
    let tets = r#"{"vertices": [[0,0,0],[1,0,0],[0,1,0],[0,0,1]], "tets": [[0,1,2,3],[3,2,1,0]]}"#;
    assert_too_large(
        |limits| read_json_complex(tets.as_bytes(), limits),
        exact,
        &[(Cap::Triangles(1), Location::Element("tet", 1))],
    );
}

#[test]
fn mutated_bytes_never_panic() {
    let limits = read_limits(20, 20);
    let seeds = [
        SQUARE.to_string(),
        r#"{"tets": [[0,1,2,3]], "vertices": [[0,0,0,1],[1,0,0,1],[0,1,0,1],[0,0,1,1]], "x": null}"#
            .to_string(),
    ]
    .map(String::into_bytes);
    let alphabet = b" \n,:[]{}\"-.0123456789eEtnul\x00\xff";
    // One to four edits as in `mutate`, but without its random bytes.
    let edit = |bytes: &mut Vec<u8>, rng: &mut SplitMix64| {
        for _ in 0..1 + rng.below(4) {
            let at = rng.below(bytes.len() as u64) as usize;
            match rng.below(3) {
                0 => bytes[at] = alphabet[rng.below(alphabet.len() as u64) as usize],
                1 => bytes.truncate(at),
                _ => {
                    bytes.remove(at);
                }
            }
            if bytes.is_empty() {
                break;
            }
        }
    };
    read_edited(0x2545_f491_4f6c_dd1d, &seeds, edit, |bytes| {
        if let Ok(c) = read_json_complex(bytes, &limits) {
            let n = c.vertex_count() as u32;
            match c.cells {
                Cells::Triangles(t) => assert!(t.iter().flatten().all(|&i| i < n)),
                Cells::Tetrahedra(t) => assert!(t.iter().flatten().all(|&i| i < n)),
            }
        }
    });
}

/// Timing on a 100k-vertex, 200k-face JSON mesh.
/// Run with `cargo test --release --lib formats::json::mesh -- --ignored --nocapture`.
#[test]
#[ignore]
fn time_100k_vertices() {
    let side = 316usize;
    let n = side * side;
    let mut text = String::with_capacity(n * 80);
    text.push_str("{\"vertices\": [");
    for i in 0..n {
        let (u, v) = (
            (i % side) as f64 / side as f64,
            (i / side) as f64 / side as f64,
        );
        let sep = if i > 0 { "," } else { "" };
        text.push_str(&format!("{sep}[{u:.17},{v:.17},{:.17}]", (u * v).sin()));
    }
    text.push_str("], \"faces\": [");
    for r in 0..side - 1 {
        for c in 0..side - 1 {
            let a = r * side + c;
            let sep = if r + c > 0 { "," } else { "" };
            text.push_str(&format!(
                "{sep}[{a},{},{}],[{a},{},{}]",
                a + 1,
                a + side + 1,
                a + side + 1,
                a + side
            ));
        }
    }
    text.push_str("]}");
    let start = std::time::Instant::now();
    let mesh = read_json_mesh(text.as_bytes(), &ReadLimits::default()).unwrap();
    let elapsed = start.elapsed();
    eprintln!(
        "{:.1} MB, {} vertices, {} triangles: {elapsed:?}",
        text.len() as f64 / 1e6,
        mesh.positions.len(),
        mesh.triangles.len()
    );
}
