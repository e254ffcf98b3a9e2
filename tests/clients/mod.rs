//! The documented clients (docs/quickstart.md) against the real release server: the Python
//! client `docs/clients/quickstart.py` (requests, numpy, trimesh) and the web client
//! `docs/clients/web/client.js` in headless Chromium (driven by `check.mjs` with
//! playwright-core; three.js from npm), including the render check of the curvature plot.
//!
//! They need Python 3 with `docs/clients/requirements.txt`, Node.js with
//! `(cd docs/clients/web && npm ci)`, and Chromium at /usr/bin/chromium (or `$CHROMIUM`);
//! `.ci/run` provides all three. Missing, the tests fail and say what to install; they never
//! skip.

use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use crate::service::support::free_address;

const REPO: &str = env!("CARGO_MANIFEST_DIR");

fn repo(path: &str) -> PathBuf {
    Path::new(REPO).join(path)
}

/// A scratch folder of its own for each test.
fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("beltrami-clients-{}-{test}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `beltrami serve` on a free port of 127.0.0.1, killed when dropped.
struct ServeProcess {
    child: Child,
    base: String,
}

impl ServeProcess {
    fn start() -> Self {
        // A port the system just handed out; the server binds it right after.
        let address = free_address();
        let child = Command::new(env!("CARGO_BIN_EXE_beltrami"))
            .args(["serve", "--bind", &address, "--workers", "2"])
            .args(["--compute-threads", "2"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("beltrami serve starts");
        let deadline = Instant::now() + Duration::from_secs(20);
        while TcpStream::connect(&address).is_err() {
            assert!(
                Instant::now() < deadline,
                "beltrami serve never listened on {address}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        ServeProcess {
            child,
            base: format!("http://{address}"),
        }
    }
}

impl Drop for ServeProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Runs `program ARGS` in the repository, or fails saying how to install what is missing.
fn run(program: &str, args: &[&std::ffi::OsStr], install: &str) -> Output {
    Command::new(program)
        .args(args)
        .current_dir(REPO)
        .output()
        .unwrap_or_else(|e| panic!("{program} cannot be run ({e}): {install}"))
}

/// Fails with the command's output unless it exited 0.
fn assert_success(what: &str, out: &Output) {
    assert!(
        out.status.success(),
        "{what} failed ({}):\n--- stdout\n{}\n--- stderr\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The test mesh: `beltrami generate torus` (4,608 vertices; H and K of both signs).
fn torus(dir: &Path) -> PathBuf {
    let path = dir.join("torus.obj");
    let out = Command::new(env!("CARGO_BIN_EXE_beltrami"))
        .args(["generate", "torus", "-o"])
        .arg(&path)
        .output()
        .unwrap();
    assert_success("beltrami generate torus", &out);
    path
}

#[test]
fn the_python_quick_start_runs_against_the_server() {
    let python = "install Python 3 and `python3 -m pip install -r docs/clients/requirements.txt`";
    let modules = run(
        "python3",
        &["-c".as_ref(), "import requests, numpy, trimesh".as_ref()],
        python,
    );
    assert_success(&format!("python3 -c 'import ...' ({python})"), &modules);
    let dir = scratch("python");
    let mesh = torus(&dir);
    let server = ServeProcess::start();
    let out = run(
        "python3",
        &[
            repo("docs/clients/quickstart.py").as_os_str(),
            server.base.as_ref(),
            mesh.as_os_str(),
            dir.as_os_str(),
        ],
        python,
    );
    assert_success("docs/clients/quickstart.py", &out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("vertices 4608"), "{stdout}");
    assert!(stdout.contains("succeeded"), "{stdout}");
    let glb = std::fs::read(dir.join("plot.glb")).unwrap();
    assert_eq!(&glb[..4], b"glTF", "plot.glb is a GLB");
    let smoothed = std::fs::read_to_string(dir.join("smooth.obj")).unwrap();
    assert_eq!(
        smoothed.lines().filter(|l| l.starts_with("v ")).count(),
        4608
    );
}

/// `node docs/clients/web/check.mjs MODE BASE torus.obj` against a fresh server.
fn web_check(mode: &str) {
    let web = repo("docs/clients/web");
    assert!(
        web.join("node_modules/three").is_dir()
            && web.join("node_modules/playwright-core").is_dir(),
        "docs/clients/web/node_modules is missing: run `(cd docs/clients/web && npm ci)`"
    );
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    assert!(
        Path::new(&chromium).exists(),
        "{chromium} is missing: `apt-get install -y chromium` (or set CHROMIUM)"
    );
    let dir = scratch(&format!("web-{mode}"));
    let mesh = torus(&dir);
    let server = ServeProcess::start();
    let out = run(
        "node",
        &[
            web.join("check.mjs").as_os_str(),
            mode.as_ref(),
            server.base.as_ref(),
            mesh.as_os_str(),
        ],
        "install Node.js (20 or later)",
    );
    assert_success(&format!("docs/clients/web/check.mjs {mode}"), &out);
}

/// `client.js` in a page: fetch (JSON, and a job through 202), and the GLB in three.js with
/// its custom attributes lower-cased.
#[test]
fn the_web_client_runs_in_chromium() {
    web_check("client");
}

/// The plot of an untextured and of a textured mesh, rendered by three.js with a viewer's
/// lights: its pixels are the colormap's colours (issue 25: an unlit, untextured plot
/// material).
#[test]
fn the_plot_renders_as_its_colormap_in_three_js() {
    web_check("render");
}

/// The code docs/quickstart.md shows is the code these tests run: each block after an
/// `<!-- file: PATH -->` line is that file, byte for byte.
#[test]
fn the_quick_start_shows_the_files_the_tests_run() {
    let doc = std::fs::read_to_string(repo("docs/quickstart.md")).unwrap();
    let mut shown = 0;
    let mut rest = doc.as_str();
    while let Some(at) = rest.find("<!-- file: ") {
        let marker = &rest[at + "<!-- file: ".len()..];
        let path = &marker[..marker.find(" -->").expect("`<!-- file: PATH -->`")];
        let fence = marker.find("```").expect("a code block after the marker");
        let body = &marker[fence..];
        let body = &body[body.find('\n').unwrap() + 1..];
        let end = body.find("\n```\n").expect("the code block's end");
        let code = &body[..end + 1];
        let file = std::fs::read_to_string(repo(path)).unwrap();
        assert_eq!(
            code, file,
            "docs/quickstart.md's block for {path} differs from the file"
        );
        shown += 1;
        rest = &body[end..];
    }
    assert!(
        shown >= 2,
        "docs/quickstart.md shows {shown} files, expected the two clients"
    );
}
