//! A PostgreSQL server for the tests (the store's conformance suite, and the integration tests,
//! which include this file with `#[path]`): one server per test binary, started on first use
//! in a temporary directory on a free loopback port (its unix socket in that directory), and
//! one fresh database per test, so tests stay parallel.
//!
//! PostgreSQL refuses to run as root, and the tests run as root in CI: then `initdb` and
//! `pg_ctl` run as the `postgres` user through `runuser`. A watchdog process stops the server
//! and removes its directory once the test binary has exited. Only `std` and `uuid` are used
//! (this file is compiled into two crates).

use std::os::unix::fs::MetadataExt as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;

/// Where Debian's PostgreSQL 15 puts its programs (other versions are looked for beside it).
const PREFERRED_BIN: &str = "/usr/lib/postgresql/15/bin";

/// A running server: its programs and its port.
struct TestServer {
    bin: PathBuf,
    port: u16,
}

/// The URL of a new, empty database on this test binary's server (started on first use).
/// Panics with what to install when PostgreSQL is missing.
pub fn fresh_database_url() -> String {
    static SERVER: OnceLock<Result<TestServer, String>> = OnceLock::new();
    let server = SERVER
        .get_or_init(TestServer::start)
        .as_ref()
        .unwrap_or_else(|e| panic!("{e}"));
    let name = format!("t_{}", uuid::Uuid::new_v4().simple());
    let port = server.port.to_string();
    let created = Command::new(server.bin.join("createdb"))
        .args(["-h", "127.0.0.1", "-p", &port, "-U", "postgres", &name])
        .output()
        .expect("running createdb");
    assert!(
        created.status.success(),
        "createdb {name} failed: {}",
        String::from_utf8_lossy(&created.stderr)
    );
    format!("postgres://postgres@127.0.0.1:{port}/{name}")
}

/// The directory of `initdb`: PostgreSQL 15's, else the newest installed.
fn find_bin() -> Result<PathBuf, String> {
    let preferred = Path::new(PREFERRED_BIN);
    if preferred.join("initdb").is_file() {
        return Ok(preferred.to_path_buf());
    }
    let mut found: Vec<PathBuf> = std::fs::read_dir("/usr/lib/postgresql")
        .into_iter()
        .flatten()
        .flatten()
        .map(|entry| entry.path().join("bin"))
        .filter(|bin| bin.join("initdb").is_file())
        .collect();
    found.sort();
    found.pop().ok_or_else(|| {
        "the PostgreSQL tests need a PostgreSQL server (no /usr/lib/postgresql/*/bin/initdb): \
         apt-get install postgresql"
            .to_string()
    })
}

/// Whether this process runs as root (PostgreSQL's programs then run as `postgres`).
fn is_root() -> bool {
    std::fs::metadata("/proc/self").is_ok_and(|m| m.uid() == 0)
}

/// `program` with `args`, as the `postgres` user when this process is root.
fn as_postgres(program: &Path, args: &[&str]) -> Command {
    let mut command = if is_root() {
        let mut c = Command::new("runuser");
        c.args(["-u", "postgres", "--"]).arg(program);
        c
    } else {
        Command::new(program)
    };
    command.args(args);
    command
}

/// Runs `command`; its failure is an error saying `what` failed, with its output.
fn run(mut command: Command, what: &str) -> Result<(), String> {
    let output = command
        .output()
        .map_err(|e| format!("{what}: could not run {command:?}: {e}"))?;
    if output.status.success() {
        return Ok(());
    }
    Err(format!(
        "{what} failed ({}): {}{}",
        output.status,
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    ))
}

impl TestServer {
    fn start() -> Result<Self, String> {
        let bin = find_bin()?;
        let dir = std::env::temp_dir().join(format!(
            "beltrami-pg-{}-{}",
            std::process::id(),
            uuid::Uuid::new_v4().simple()
        ));
        std::fs::create_dir_all(&dir).map_err(|e| format!("creating {dir:?}: {e}"))?;
        if is_root() {
            let mut chown = Command::new("chown");
            chown.args(["-R", "postgres:postgres"]).arg(&dir);
            run(chown, "chown of the PostgreSQL test directory")?;
        }
        let data = dir.join("data");
        let (data_arg, dir_arg) = (data.to_string_lossy(), dir.to_string_lossy());
        run(
            as_postgres(
                &bin.join("initdb"),
                &[
                    "-D",
                    &data_arg,
                    "-U",
                    "postgres",
                    "-A",
                    "trust",
                    "-E",
                    "UTF8",
                    "--no-sync",
                ],
            ),
            "initdb",
        )?;
        let log = dir.join("server.log");
        let mut last_error = String::new();
        // A free port may be taken between the probe and the server's bind: try a few.
        for _ in 0..5 {
            let port = std::net::TcpListener::bind("127.0.0.1:0")
                .and_then(|l| l.local_addr())
                .map_err(|e| format!("finding a free port: {e}"))?
                .port();
            let options = format!(
                "-p {port} -k {dir_arg} -c listen_addresses=127.0.0.1 -c fsync=off \
                 -c synchronous_commit=off -c full_page_writes=off -c max_connections=400"
            );
            let started = run(
                as_postgres(
                    &bin.join("pg_ctl"),
                    &[
                        "-D",
                        &data_arg,
                        "-l",
                        &log.to_string_lossy(),
                        "-o",
                        &options,
                        "-w",
                        "-t",
                        "60",
                        "start",
                    ],
                ),
                "pg_ctl start",
            );
            match started {
                Ok(()) => {
                    spawn_watchdog(&bin, &data, &dir)?;
                    return Ok(Self { bin, port });
                }
                Err(e) => {
                    let server_log = std::fs::read_to_string(&log).unwrap_or_default();
                    last_error = format!("{e}\nserver log:\n{server_log}");
                }
            }
        }
        Err(format!(
            "the PostgreSQL test server did not start: {last_error}"
        ))
    }
}

/// Starts a process, in a session of its own, that waits for this test binary to exit, then
/// stops the server (immediately: its data is thrown away) and removes `dir`.
fn spawn_watchdog(bin: &Path, data: &Path, dir: &Path) -> Result<(), String> {
    let pg_ctl = bin.join("pg_ctl");
    let stop = if is_root() {
        format!("runuser -u postgres -- '{}'", pg_ctl.display())
    } else {
        format!("'{}'", pg_ctl.display())
    };
    let script = format!(
        "while kill -0 {pid} 2>/dev/null; do sleep 1; done; \
         {stop} -D '{data}' -m immediate stop; rm -rf '{dir}'",
        pid = std::process::id(),
        data = data.display(),
        dir = dir.display(),
    );
    Command::new("setsid")
        .args(["sh", "-c", &script])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .map(drop)
        .map_err(|e| format!("starting the PostgreSQL test server's watchdog: {e}"))
}
