use super::*;
use crate::engine::shapes::SplitMix64;

/// Reads with one chunk and with tiny chunks, checks they agree, returns the result.
fn read_all_ways(bytes: &[u8], limits: &ObjLimits) -> Result<ObjMesh, ObjError> {
    let single = read_obj_with_chunk_size(bytes, limits, usize::MAX);
    for chunk_size in [1, 7, 64] {
        assert_eq!(
            read_obj_with_chunk_size(bytes, limits, chunk_size),
            single,
            "chunk size {chunk_size}"
        );
    }
    assert_eq!(read_obj(bytes, limits), single);
    single
}

fn check(text: &str) -> Result<ObjMesh, ObjError> {
    read_all_ways(text.as_bytes(), &ObjLimits::default())
}

fn syntax_line(result: Result<ObjMesh, ObjError>) -> usize {
    match result {
        Err(ObjError::Syntax { line, .. }) => line,
        other => panic!("expected a syntax error, got {other:?}"),
    }
}

const SQUARE: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n";

#[test]
fn single_triangle() {
    let mesh = check("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    assert_eq!(
        mesh.positions,
        vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    );
    assert_eq!(mesh.triangles, vec![[0, 1, 2]]);
    assert_eq!(mesh.polygon_count, 1);
    assert_eq!(mesh.triangulated_polygons, 0);
    assert_eq!(mesh.ignored_records, 0);
}

#[test]
fn index_forms() {
    let text = format!(
        "{SQUARE}vt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\n\
         f 1/1 2/2 3/3\nf 1//1 3//1 4//1\nf 1/1/1 2/2/1 4/3/1\nf -4 -3 -1\nf -2/1/1 -1//1 -4/2\n\
         f 1// 2// 3//\nf 1/ 2/1/ 3/1\n"
    );
    let mesh = check(&text).unwrap();
    assert_eq!(
        mesh.triangles,
        vec![
            [0, 1, 2],
            [0, 2, 3],
            [0, 1, 3],
            [0, 1, 3],
            [2, 3, 0],
            [0, 1, 2],
            [0, 1, 2]
        ]
    );
    for bad in [
        "f 1/x 2 3\n",
        "f 1//x 2 3\n",
        "f 1/// 2 3\n",
        "f 1/1/1/1 2 3\n",
    ] {
        assert!(check(&format!("{SQUARE}{bad}")).is_err(), "{bad}");
    }
}

#[test]
fn negative_indices_are_relative_to_the_line() {
    // -1 means the latest `v` above the `f` line, not the last of the file.
    let mesh = check("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\nv 5 5 5\nf -4 -3 -1\n").unwrap();
    assert_eq!(mesh.triangles, vec![[0, 1, 2], [0, 1, 3]]);
}

#[test]
fn polygons_are_fan_triangulated_keeping_winding() {
    let text = "v 0 0 0\nv 1 0 0\nv 2 1 0\nv 1 2 0\nv 0 1 0\nf 1 2 3 4\nf 5 4 3 2 1\n";
    let mesh = check(text).unwrap();
    assert_eq!(
        mesh.triangles,
        vec![[0, 1, 2], [0, 2, 3], [4, 3, 2], [4, 2, 1], [4, 1, 0]]
    );
    assert_eq!(mesh.polygon_count, 2);
    assert_eq!(mesh.triangulated_polygons, 2);
}

#[test]
fn objects_and_groups_use_global_indices() {
    let text = "mtllib scene.mtl\no first\ng a\nusemtl red\ns 1\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n\
                o second\ng b\nusemtl blue\ns off\nv 0 0 1\nv 1 0 1\nv 0 1 1\nf 4 5 6\nf -3 -2 -1\n";
    let mesh = check(text).unwrap();
    assert_eq!(mesh.positions.len(), 6);
    assert_eq!(mesh.triangles, vec![[0, 1, 2], [3, 4, 5], [3, 4, 5]]);
    assert_eq!(mesh.ignored_records, 0);
}

#[test]
fn unreferenced_vertices_are_kept_in_order() {
    let text = "v 9 9 9\nv 0 0 0\nv 8 8 8\nv 1 0 0\nv 0 1 0\nv 7 7 7\nf 2 4 5\n";
    let mesh = check(text).unwrap();
    let xs: Vec<f64> = mesh.positions.iter().map(|p| p[0]).collect();
    assert_eq!(xs, vec![9.0, 0.0, 8.0, 1.0, 0.0, 7.0]);
    assert_eq!(mesh.triangles, vec![[1, 3, 4]]);
}

#[test]
fn forward_references_are_allowed() {
    let mesh = check("f 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n").unwrap();
    assert_eq!(mesh.triangles, vec![[0, 1, 2]]);
}

#[test]
fn crlf_comments_blanks_and_missing_final_newline() {
    let text = "# header\r\n\r\n  v 0 0 0 # origin\r\nv\t1 0 0\r\nv 0 1 0#tight\r\n\t\r\n\
                f 1 2 3 # face\r\nf 3 2 1";
    let mesh = check(text).unwrap();
    assert_eq!(mesh.positions[1], [1.0, 0.0, 0.0]);
    assert_eq!(mesh.triangles, vec![[0, 1, 2], [2, 1, 0]]);
    assert_eq!(mesh.ignored_records, 0);
    // Line numbers still count CRLF lines and the unterminated last one.
    let err = check("v 0 0 0\r\nv 1 0 0\r\nv 0 1 0\r\nf 1 2 x").unwrap_err();
    assert_eq!(syntax_line(Err(err)), 4);
}

#[test]
fn extra_vertex_numbers_are_ignored() {
    let text = "v 0 0 0 1\nv 1 0 0 0.5 0.2 0.3\nv 0 1 0 1 0 0 1\nf 1 2 3\n";
    let mesh = check(text).unwrap();
    assert_eq!(mesh.positions[1], [1.0, 0.0, 0.0]);
    assert_eq!(mesh.positions[2], [0.0, 1.0, 0.0]);
}

#[test]
fn number_formats() {
    let mesh = check("v 1e-3 -2.5E+2 +.5\nv 1. 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    assert_eq!(mesh.positions[0], [1e-3, -250.0, 0.5]);
    assert_eq!(mesh.positions[1], [1.0, 0.0, 0.0]);
}

#[test]
fn ignored_records_are_counted() {
    let text = format!(
        "{SQUARE}l 1 2\np 3\ncstype bezier\nvp 0.5\nf 1 2 3\nfoo bar\nmtllib /etc/passwd\n"
    );
    let mesh = check(&text).unwrap();
    assert_eq!(mesh.ignored_records, 4);
    assert_eq!(mesh.polygon_count, 1);
}

#[test]
fn non_utf8_is_tolerated_outside_v_and_f() {
    let mut bytes = b"# caf\xe9\nv 0 0 0\nv 1 0 0\nv 0 1 0\n".to_vec();
    bytes.extend_from_slice(b"o obj\xff\xfe\ng \x80\nf 1 2 3 # \xc3\n");
    let mesh = read_all_ways(&bytes, &ObjLimits::default()).unwrap();
    assert_eq!(mesh.triangles.len(), 1);
}

#[test]
fn non_utf8_in_v_or_f_is_a_syntax_error() {
    let limits = ObjLimits::default();
    let v = b"v 0 0 0\nv 1 \xe9 0\nv 0 1 0\nf 1 2 3\n";
    assert_eq!(syntax_line(read_all_ways(v, &limits)), 2);
    let f = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\xff\n";
    assert_eq!(syntax_line(read_all_ways(f, &limits)), 4);
}

#[test]
fn syntax_errors_name_the_line() {
    let cases: [(&str, usize); 12] = [
        ("v 0 0 0\nv 1 0\n", 2),                         // missing coordinate
        ("v 0 0 0\nv\n", 2),                             // no coordinates
        ("v 0 0 0\nv 1 0 zero\n", 2),                    // bad number
        ("v 0 0 0\nv 1 0 0 w\n", 2),                     // bad extra number
        ("v 0 0 0\nv 1 0 0\nf 1 2\n", 3),                // too few face vertices
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", 4),     // index 0
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3x\n", 4),    // trailing junk
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2//1/ 3\n", 4), // a fourth field
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2/a 3\n", 4),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2/1/1/1 3\n", 4),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999\n", 4),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 - 3\n", 4),
    ];
    for (text, line) in cases {
        assert_eq!(syntax_line(check(text)), line, "{text:?}");
    }
}

#[test]
fn index_out_of_range_keeps_the_written_index() {
    let err = check("v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 1 2 4\n").unwrap_err();
    assert_eq!(
        err,
        ObjError::IndexOutOfRange {
            line: 5,
            index: 4,
            vertex_count: 3
        }
    );
    // Negative indices only see the `v` lines above.
    let err = check("v 0 0 0\nv 1 0 0\nf -1 -2 -3\nv 0 1 0\n").unwrap_err();
    assert_eq!(
        err,
        ObjError::IndexOutOfRange {
            line: 3,
            index: -3,
            vertex_count: 2
        }
    );
    assert_eq!(
        err.to_string(),
        "line 3: face refers to vertex -3 but only 2 `v` records exist"
    );
}

#[test]
fn non_finite_coordinates() {
    for bad in ["nan", "inf", "-inf", "NaN", "infinity", "1e999"] {
        let text = format!("v 0 0 0\nv 1 {bad} 0\nv 0 1 0\nf 1 2 3\n");
        assert_eq!(
            check(&text),
            Err(ObjError::NonFiniteCoordinate { line: 2, vertex: 1 }),
            "{bad}"
        );
    }
}

#[test]
fn repeated_vertex() {
    let text = format!("{SQUARE}f 1 2 3\nf 1 2 3 -3\n");
    assert_eq!(
        check(&text),
        Err(ObjError::RepeatedVertex { line: 6, vertex: 1 })
    );
    // Large polygons take the hashing path; same answer: the first repeat in order.
    let mut big = String::new();
    for i in 0..40 {
        big.push_str(&format!("v {i} 0 0\n"));
    }
    let face: Vec<String> = (1..=40).chain([7, 3]).map(|i| i.to_string()).collect();
    big.push_str(&format!("f {}\n", face.join(" ")));
    assert_eq!(
        check(&big),
        Err(ObjError::RepeatedVertex {
            line: 41,
            vertex: 6
        })
    );
}

#[test]
fn empty_inputs() {
    assert_eq!(check(""), Err(ObjError::NoVertices));
    assert_eq!(check("# nothing\n\n"), Err(ObjError::NoVertices));
    assert_eq!(check("v 0 0 0\nv 1 0 0\n"), Err(ObjError::NoFaces));
    assert_eq!(
        check("f 1 2 3\n"),
        Err(ObjError::IndexOutOfRange {
            line: 1,
            index: 1,
            vertex_count: 0
        })
    );
}

#[test]
fn limits() {
    let text = format!("{SQUARE}f 1 2 3 4\nf 1 2 3\n").into_bytes();
    let exact = ObjLimits {
        max_vertices: 4,
        max_triangles: 3,
    };
    assert_eq!(read_all_ways(&text, &exact).unwrap().triangles.len(), 3);
    let few_vertices = ObjLimits {
        max_vertices: 3,
        ..exact
    };
    let few_triangles = ObjLimits {
        max_triangles: 2,
        ..exact
    };
    for (limits, what, limit) in [
        (few_vertices, "vertices", 3),
        (few_triangles, "triangles", 2),
    ] {
        assert_eq!(
            read_all_ways(&text, &limits),
            Err(ObjError::TooLarge { what, limit }),
            "{what}"
        );
    }
    // An error before the record crossing a limit wins, as in a line-by-line reader.
    let text = format!("{SQUARE}f 1 2 x\nf 1 2 3 4\nf 1 2 3\n").into_bytes();
    assert_eq!(syntax_line(read_all_ways(&text, &few_triangles)), 5);
    assert_eq!(
        ObjError::TooLarge {
            what: "vertices",
            limit: 3
        }
        .to_string(),
        "the file has more than 3 vertices"
    );
}

/// A valid OBJ of `n` lines, then `bad` inserted as line `at` (1-based).
fn long_file_with(bad: &str, at: usize, n: usize) -> String {
    let mut lines = vec!["v 0 0 0", "v 1 0 0", "v 0 1 0"];
    while lines.len() < n {
        lines.push("f 1 2 3");
    }
    lines.insert(at - 1, bad);
    lines.join("\n") + "\n"
}

#[test]
fn errors_in_later_chunks_name_the_right_line() {
    let limits = ObjLimits::default();
    let cases = [
        (
            "f 1 2 9",
            ObjError::IndexOutOfRange {
                line: 157,
                index: 9,
                vertex_count: 3,
            },
        ),
        (
            "f 1 2 -9",
            ObjError::IndexOutOfRange {
                line: 157,
                index: -9,
                vertex_count: 3,
            },
        ),
        (
            "v 1 nan 2",
            ObjError::NonFiniteCoordinate {
                line: 157,
                vertex: 3,
            },
        ),
        (
            "f 1 2 1",
            ObjError::RepeatedVertex {
                line: 157,
                vertex: 0,
            },
        ),
    ];
    for (bad, expected) in cases {
        let text = long_file_with(bad, 157, 300);
        for chunk_size in [1, 16, 100, 1000] {
            let got = read_obj_with_chunk_size(text.as_bytes(), &limits, chunk_size);
            assert_eq!(got, Err(expected.clone()), "{bad} / {chunk_size}");
        }
    }
    let text = long_file_with("f 1 2", 157, 300);
    for chunk_size in [1, 16, 100, 1000] {
        let got = read_obj_with_chunk_size(text.as_bytes(), &limits, chunk_size);
        assert_eq!(syntax_line(got), 157);
    }
    // Two errors in different chunks: the earlier one is reported.
    let text = long_file_with("f 1 2 9", 250, 300);
    let text = text.replacen("f 1 2 3\n", "f 0 1 2\n", 100);
    for chunk_size in [1, 16, 100, 1000] {
        let got = read_obj_with_chunk_size(text.as_bytes(), &limits, chunk_size);
        assert_eq!(syntax_line(got), 4, "{chunk_size}");
    }
}

#[test]
fn chunk_splitting() {
    let text = b"a\nbb\nccc\n\nd";
    for size in 1..text.len() + 2 {
        let chunks = split_chunks(text, size);
        assert_eq!(chunks.concat(), text.to_vec());
        for c in &chunks[..chunks.len() - 1] {
            assert!(c.ends_with(b"\n") && c.len() >= size.min(text.len()));
        }
    }
    assert!(split_chunks(b"", 4).is_empty());
}

/// A random valid OBJ mixing every supported form; with `vertices` vertices up front
/// plus more interleaved.
fn random_obj(rng: &mut SplitMix64, vertices: usize, faces: usize) -> String {
    let mut out = String::new();
    let mut count = 0usize;
    let vertex = |out: &mut String, rng: &mut SplitMix64, count: &mut usize| {
        let x = (rng.next_u64() as f64 / u64::MAX as f64 - 0.5) * 1e3;
        let sep = if rng.below(4) == 0 { "\t" } else { " " };
        out.push_str(&format!("v {x}{sep}{} {:e}", rng.below(100), x / 7.0));
        if rng.below(5) == 0 {
            out.push_str(" 1.0 0.5 0.25");
        }
        *count += 1;
    };
    for _ in 0..vertices {
        vertex(&mut out, rng, &mut count);
        out.push_str(if rng.below(3) == 0 { "\r\n" } else { "\n" });
    }
    for _ in 0..faces {
        match rng.below(12) {
            0 => vertex(&mut out, rng, &mut count),
            1 => out.push_str("# a comment"),
            2 => out.push_str(&format!("o part{}", rng.below(9))),
            3 => out.push_str("vt 0.5 0.5"),
            4 => out.push_str("l 1 2"),
            _ => {
                let n = (3 + rng.below(4) as usize).min(count);
                let mut picked: Vec<usize> = Vec::new();
                while picked.len() < n {
                    let v = rng.below(count as u64) as usize;
                    if !picked.contains(&v) {
                        picked.push(v);
                    }
                }
                out.push('f');
                for v in picked {
                    let i = if rng.below(2) == 0 {
                        (v + 1).to_string()
                    } else {
                        format!("-{}", count - v)
                    };
                    let form = match rng.below(4) {
                        0 => i,
                        1 => format!("{i}/1"),
                        2 => format!("{i}//2"),
                        _ => format!("{i}/3/-1"),
                    };
                    out.push(' ');
                    out.push_str(&form);
                }
            }
        }
        out.push_str(if rng.below(3) == 0 { "\r\n" } else { "\n" });
    }
    out
}

#[test]
fn parity_between_chunkings() {
    let mut rng = SplitMix64::new(0x9e37_79b9_7f4a_7c15);
    let limits = ObjLimits::default();
    for round in 0..20 {
        let text = random_obj(&mut rng, 5 + round * 3, 200);
        let single = read_obj_with_chunk_size(text.as_bytes(), &limits, usize::MAX).unwrap();
        let chunked = read_obj_with_chunk_size(text.as_bytes(), &limits, 64).unwrap();
        assert_eq!(chunked, single);
        assert!(single.polygon_count > 0 && single.triangles.len() >= single.polygon_count);

        // With one line corrupted, every chunking still reports the same first error.
        let mut lines: Vec<&str> = text.lines().collect();
        let at = rng.below(lines.len() as u64) as usize;
        let bad = ["f 1 2", "v 1 2", "f 0 1 2", "v nan 0 0", "f 1 1 2"][round % 5];
        lines[at] = bad;
        let corrupt = lines.join("\n");
        let single = read_obj_with_chunk_size(corrupt.as_bytes(), &limits, usize::MAX);
        assert!(single.is_err());
        for chunk_size in [1, 64, 300] {
            let got = read_obj_with_chunk_size(corrupt.as_bytes(), &limits, chunk_size);
            assert_eq!(got, single, "round {round}, chunk size {chunk_size}");
        }
    }
}

#[test]
fn mutated_bytes_never_panic_and_chunkings_agree() {
    let mut rng = SplitMix64::new(0x2545_f491_4f6c_dd1d);
    let limits = ObjLimits {
        max_vertices: 40,
        max_triangles: 60,
    };
    let alphabet = b" \t\r\n#/-+.0123456789eEnafvlpx\xff\xc3";
    for _ in 0..300 {
        let mut bytes = random_obj(&mut rng, 6, 30).into_bytes();
        for _ in 0..1 + rng.below(4) {
            let at = rng.below(bytes.len() as u64) as usize;
            bytes[at] = alphabet[rng.below(alphabet.len() as u64) as usize];
        }
        let single = read_obj_with_chunk_size(&bytes, &limits, usize::MAX);
        for chunk_size in [1, 13, 64] {
            assert_eq!(
                read_obj_with_chunk_size(&bytes, &limits, chunk_size),
                single
            );
        }
    }
}

/// Timing on a generated 1M-vertex / 2M-face mesh, in the style of the benchmark file.
/// Run with `cargo test --release --lib formats::obj -- --ignored --nocapture`.
#[test]
#[ignore]
fn time_large_mesh() {
    let side = 1024usize;
    let mut text = String::with_capacity(120 << 20);
    // Points on the unit sphere printed like `%.17g`, as the benchmark file is.
    for i in 0..side * side + 2 {
        let (theta, phi) = (
            i as f64 * 2.399_963,
            (1.0 - 2.0 * i as f64 / (side * side + 1) as f64).acos(),
        );
        let (x, y, z) = (phi.sin() * theta.cos(), phi.sin() * theta.sin(), phi.cos());
        text.push_str(&format!("v {x:.17} {y:.17} {z:.17}\n"));
    }
    // 2^21 faces over the 2^20 + 2 vertices, wrapping around like a torus.
    let n = side * side + 2;
    for cell in 0..side * side {
        let [a, b, c, d] = [0, 1, side, side + 1].map(|o| (cell + o) % n + 1);
        text.push_str(&format!("f {a} {b} {d}\nf {a} {d} {c}\n"));
    }
    let bytes = text.into_bytes();
    let start = std::time::Instant::now();
    let mesh = read_obj(&bytes, &ObjLimits::default()).unwrap();
    let elapsed = start.elapsed();
    eprintln!(
        "{} MB, {} vertices, {} triangles, {} threads: {:?}",
        bytes.len() >> 20,
        mesh.positions.len(),
        mesh.triangles.len(),
        rayon::current_num_threads(),
        elapsed
    );
}
