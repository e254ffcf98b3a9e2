//! Operating the service: the access log of `beltrami serve` (read from its stderr) and the
//! Prometheus text of `/metrics` (parsed).

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader};
use std::process::{Child, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use super::support::*;

/// `beltrami serve` on an ephemeral port with stderr piped (not a terminal); killed on drop.
pub(super) struct ServeProcess {
    child: Child,
    lines: mpsc::Receiver<String>,
    /// Every stderr line read so far.
    seen: Vec<String>,
}

impl ServeProcess {
    fn start() -> Self {
        Self::start_with(&["--workers", "1"])
    }

    /// With these flags after `serve --bind 127.0.0.1:0 --compute-threads 1`.
    pub(super) fn start_with(flags: &[&str]) -> Self {
        let mut child = serve_command("127.0.0.1:0")
            .args(flags)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stderr = child.stderr.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        ServeProcess {
            child,
            lines,
            seen: Vec::new(),
        }
    }

    /// The process id, for `/proc/PID/status`.
    pub(super) fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The client of the server, once it says it is listening.
    pub(super) fn api(&mut self) -> Api {
        let listening = self.line_where(|l| l.contains("listening"));
        let address = field(&listening, "address").expect(&listening).to_string();
        Api {
            base: format!("http://{address}"),
            client: reqwest::Client::new(),
        }
    }

    /// The first stderr line, read already or next (20 s at most), that satisfies `wanted`:
    /// for the lines of the start, which come before "listening" or after it.
    pub(super) fn logged(&mut self, wanted: impl Fn(&str) -> bool) -> String {
        match self.seen.iter().find(|l| wanted(l)) {
            Some(line) => line.clone(),
            None => self.line_where(wanted),
        }
    }

    /// The next stderr line that satisfies `wanted` (20 s at most).
    pub(super) fn line_where(&mut self, wanted: impl Fn(&str) -> bool) -> String {
        loop {
            let line = self
                .lines
                .recv_timeout(Duration::from_secs(20))
                .unwrap_or_else(|e| panic!("{e}; stderr so far: {:#?}", self.seen));
            self.seen.push(line.clone());
            if wanted(&line) {
                return line;
            }
        }
    }
}

impl Drop for ServeProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The value of `key=` in a text log line.
fn field<'a>(line: &'a str, key: &str) -> Option<&'a str> {
    line.split_whitespace()
        .find_map(|w| w.strip_prefix(key)?.strip_prefix('='))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_access_log_is_on_by_default_and_plain_text_off_a_terminal() {
    let mut serve = ServeProcess::start();
    let listening = serve.line_where(|l| l.contains("listening"));
    let address = field(&listening, "address").expect(&listening).to_string();
    let client = reqwest::Client::new();
    let r = client
        .post(format!("http://{address}/v1/curvature"))
        .header("content-type", "model/obj")
        .body(obj())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let request_id = r.headers()["x-request-id"].to_str().unwrap().to_string();
    let sent = r.bytes().await.unwrap().len();
    let line = serve.line_where(|l| l.contains("beltrami::access"));
    assert!(line.contains(" INFO "), "{line}");
    for (key, value) in [
        ("method", "POST".to_string()),
        ("route", "/v1/curvature".to_string()),
        ("status", "200".to_string()),
        ("bytes", sent.to_string()),
        ("request_id", request_id),
    ] {
        assert_eq!(field(&line, key), Some(value.as_str()), "{key} in {line}");
    }
    let duration: f64 = field(&line, "duration_ms").expect(&line).parse().unwrap();
    assert!(duration > 0.0, "{line}");
    // An unknown path is logged too, under the `unmatched` route.
    let r = client
        .get(format!("http://{address}/nowhere"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 404);
    let line = serve.line_where(|l| l.contains("beltrami::access"));
    assert_eq!(field(&line, "route"), Some("unmatched"), "{line}");
    assert_eq!(field(&line, "status"), Some("404"), "{line}");
    assert!(
        serve.seen.iter().all(|l| !l.contains('\x1b')),
        "no ANSI escapes when stderr is not a terminal: {:#?}",
        serve.seen
    );
}

/// A Prometheus text exposition: the `# HELP` and `# TYPE` names, and each sample's value by
/// its name and labels.
#[derive(Default)]
struct Exposition {
    help: BTreeSet<String>,
    types: BTreeMap<String, String>,
    samples: Vec<(String, BTreeMap<String, String>, f64)>,
}

fn parse_exposition(text: &str) -> Exposition {
    let mut e = Exposition::default();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        if let Some(rest) = line.strip_prefix("# HELP ") {
            let (name, help) = rest.split_once(' ').expect(line);
            assert!(!help.trim().is_empty(), "{line}");
            e.help.insert(name.to_string());
        } else if let Some(rest) = line.strip_prefix("# TYPE ") {
            let (name, kind) = rest.split_once(' ').expect(line);
            e.types.insert(name.to_string(), kind.to_string());
        } else {
            let (series, value) = line.rsplit_once(' ').expect(line);
            let (name, labels) = match series.split_once('{') {
                Some((n, l)) => (n, l.trim_end_matches('}')),
                None => (series, ""),
            };
            let labels = labels
                .split(',')
                .filter(|p| !p.is_empty())
                .map(|p| {
                    let (k, v) = p.split_once('=').expect(line);
                    (k.to_string(), v.trim_matches('"').to_string())
                })
                .collect();
            e.samples
                .push((name.to_string(), labels, value.parse().expect(line)));
        }
    }
    e
}

impl Exposition {
    /// The sample `name` whose labels include `labels`, or 0.
    fn value(&self, name: &str, labels: &[(&str, &str)]) -> f64 {
        self.samples
            .iter()
            .find(|(n, l, _)| {
                n == name
                    && labels
                        .iter()
                        .all(|(k, v)| l.get(*k).map(String::as_str) == Some(*v))
            })
            .map_or(0.0, |(_, _, v)| *v)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_have_help_and_type_lines_and_count_jobs_by_kind_and_status() {
    let s = Server::default().await;
    // The recorder is process-wide (other tests' jobs count too): compare before and after.
    let before = parse_exposition(&s.get("/metrics").await.text().await.unwrap());
    let r = s.post("/v1/curvature", Some("model/obj"), obj()).await;
    assert_eq!(r.status(), 200);
    let bad_index = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n".to_vec();
    let r = s.post("/v1/smooth", Some("model/obj"), bad_index).await;
    assert_eq!(r.status(), 422);
    let r = s.get("/metrics").await;
    assert!(
        r.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/plain"),
        "{:?}",
        r.headers()
    );
    let after = parse_exposition(&r.text().await.unwrap());
    // Every family that has samples has its # TYPE and # HELP lines.
    for (name, ..) in &after.samples {
        let family = ["_bucket", "_sum", "_count"]
            .iter()
            .find_map(|s| {
                name.strip_suffix(s)
                    .filter(|f| after.types.contains_key(*f))
            })
            .unwrap_or(name);
        assert!(after.types.contains_key(family), "# TYPE {family}");
        assert!(after.help.contains(family), "# HELP {family}");
    }
    for name in [
        "beltrami_http_requests_total",
        "beltrami_jobs_submitted_total",
        "beltrami_jobs_finished_total",
        "beltrami_job_duration_seconds",
        "beltrami_queue_depth",
    ] {
        assert!(after.help.contains(name), "{name}");
    }
    assert_eq!(after.types["beltrami_jobs_finished_total"], "counter");
    let grew = |name: &str, labels: &[(&str, &str)]| {
        after.value(name, labels) - before.value(name, labels)
    };
    let submitted = "beltrami_jobs_submitted_total";
    assert!(grew(submitted, &[("kind", "curvature")]) >= 1.0);
    assert!(grew(submitted, &[("kind", "smooth")]) >= 1.0);
    let finished = "beltrami_jobs_finished_total";
    assert!(grew(finished, &[("kind", "curvature"), ("status", "succeeded")]) >= 1.0);
    assert!(grew(finished, &[("kind", "smooth"), ("status", "failed")]) >= 1.0);
    s.shutdown().await.unwrap();
}
