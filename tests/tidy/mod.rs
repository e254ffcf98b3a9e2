//! Tidy tests: the architecture's invariants that the compiler does not check, read from the
//! sources (ARCHITECTURE.md, "Architecture invariants").

use std::path::{Path, PathBuf};

/// Every `.rs` file under `dir`, recursively, sorted.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

/// The code of a source file without its comments (line comments, doc comments, block
/// comments), so that prose may name what code may not use.
fn code_of(source: &str) -> String {
    let mut out = String::with_capacity(source.len());
    let mut rest = source;
    while !rest.is_empty() {
        if let Some(after) = rest.strip_prefix("//") {
            rest = after.find('\n').map_or("", |i| &after[i..]);
        } else if let Some(after) = rest.strip_prefix("/*") {
            rest = after.find("*/").map_or("", |i| &after[i + 2..]);
        } else if let Some(after) = rest.strip_prefix("'\"'") {
            // The character literal of a quote (also in `b'"'`) starts no string.
            out.push_str("'\"'");
            rest = after;
        } else if rest.starts_with('"') {
            // A string literal, kept as an empty one: messages may name anything.
            let bytes = rest.as_bytes();
            let mut i = 1;
            while i < bytes.len() && bytes[i] != b'"' {
                i += if bytes[i] == b'\\' { 2 } else { 1 };
            }
            out.push_str("\"\"");
            rest = rest.get(i + 1..).unwrap_or("");
        } else {
            let c = rest.chars().next().unwrap();
            out.push(c);
            rest = &rest[c.len_utf8()..];
        }
    }
    out
}

/// `(file, line, word)` for every use of one of `words` as a whole path segment prefix.
fn uses(dir: &str, words: &[&str]) -> Vec<String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut found = Vec::new();
    for file in rust_files(&root.join(dir)) {
        let source = std::fs::read_to_string(&file).unwrap();
        for (n, line) in code_of(&source).lines().enumerate() {
            for word in words {
                let mut start = 0;
                while let Some(at) = line[start..].find(word) {
                    let at = start + at;
                    let before = line[..at].chars().next_back();
                    let after = line[at + word.len()..].chars().next();
                    let boundary =
                        |c: Option<char>| !c.is_some_and(|c| c.is_alphanumeric() || c == '_');
                    // `std::fs` may not be preceded by a path (`my::std::fs` is not it), and
                    // `serde` must not be the start of `serde_like`.
                    if boundary(before) && boundary(after) {
                        let shown = file.strip_prefix(root).unwrap_or(&file).display();
                        found.push(format!("{shown}:{}: {word}", n + 1));
                    }
                    start = at + word.len();
                }
            }
        }
    }
    found
}

/// The engine is pure geometry on arrays: no HTTP, async runtime, serialisation, logging,
/// files or sockets, and none of the layers above it.
#[test]
fn the_engine_knows_nothing_of_io_or_the_layers_above_it() {
    let found = uses(
        "src/engine",
        &[
            "axum",
            "tokio",
            "serde",
            "serde_json",
            "tracing",
            "std::fs",
            "std::net",
            "crate::formats",
            "crate::pipeline",
            "crate::service",
        ],
    );
    assert!(
        found.is_empty(),
        "the engine must stay pure geometry (ARCHITECTURE.md):\n{}",
        found.join("\n")
    );
}

/// The CLI and the service are two front ends of the pipeline: neither imports the other
/// (the binary, src/main.rs, wires both).
#[test]
fn the_front_ends_do_not_import_each_other() {
    let cli = uses("src/cli", &["crate::service", "beltrami::service"]);
    assert!(
        cli.is_empty(),
        "the CLI must not import the service:\n{}",
        cli.join("\n")
    );
    let service = uses("src/service", &["crate::cli", "beltrami::cli"]);
    assert!(
        service.is_empty(),
        "the service must not import the CLI:\n{}",
        service.join("\n")
    );
}

/// The check finds what it looks for (so that an empty result above means something).
#[test]
fn the_tidy_check_finds_a_planted_use() {
    let code =
        code_of("use crate::service::x; // crate::pipeline in a comment\nlet s = \"tokio\";");
    assert!(code.contains("crate::service"));
    assert!(!code.contains("crate::pipeline"));
    assert!(!code.contains("tokio"));
    // A quote character does not hide the code after it.
    assert!(code_of("out.push(b'\"'); use tokio;").contains("tokio"));
    assert!(
        !uses("src/service", &["axum"]).is_empty(),
        "the service uses axum"
    );
}

/// The `[[bench]]` names Cargo.toml declares (the crate's only explicitly declared targets
/// besides the lib and the bin).
fn declared_benches(manifest: &str) -> Vec<String> {
    let mut names = Vec::new();
    let mut in_bench = false;
    for line in manifest.lines().map(str::trim) {
        if line.starts_with('[') {
            in_bench = line == "[[bench]]";
        } else if in_bench && let Some(name) = line.strip_prefix("name = ") {
            names.push(name.trim_matches('"').to_string());
        }
    }
    names
}

#[test]
fn the_dockerfile_stubs_every_declared_bench() {
    // Its dependency stage builds from Cargo.toml alone: cargo refuses a manifest whose
    // declared bench has no file, which broke the image once (a bench added, not stubbed).
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let manifest = std::fs::read_to_string(root.join("Cargo.toml")).unwrap();
    let dockerfile = std::fs::read_to_string(root.join("docker/Dockerfile")).unwrap();
    let benches = declared_benches(&manifest);
    assert!(benches.contains(&"curvature".to_string()), "{benches:?}");
    let stub_line = dockerfile
        .lines()
        .find(|l| l.contains("for bench in"))
        .expect("docker/Dockerfile stubs the benches in one `for bench in ...` loop");
    let stubbed: Vec<&str> = stub_line
        .split("for bench in")
        .nth(1)
        .and_then(|rest| rest.split(';').next())
        .unwrap_or("")
        .split_whitespace()
        .collect();
    for bench in &benches {
        assert!(
            stubbed.contains(&bench.as_str()),
            "Cargo.toml declares bench `{bench}`, which docker/Dockerfile does not stub \
             (its stubs: {stubbed:?})"
        );
    }
}
