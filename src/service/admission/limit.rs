//! The memory the process may use, for the default `--max-memory-bytes`: its cgroup's limit
//! (v2 `memory.max` of the process's own cgroup, v1 `memory.limit_in_bytes`) when one is set
//! and below the physical memory, else the physical memory (`MemTotal` of `/proc/meminfo`).

use std::fs;

use super::DEFAULT_MEMORY_SHARE;

/// The process's memory bound in bytes and where it came from (for the startup log), or `None`
/// where none can be read (not Linux): the caller then admits without a memory limit.
pub fn process_memory_bound() -> Option<(u64, &'static str)> {
    let physical = meminfo_total();
    let cgroup = cgroup_limit();
    match (cgroup, physical) {
        (Some(c), Some(p)) if c < p => Some((c, "cgroup")),
        (_, Some(p)) => Some((p, "physical memory")),
        (Some(c), None) => Some((c, "cgroup")),
        (None, None) => None,
    }
}

/// The default `--max-memory-bytes`: [`DEFAULT_MEMORY_SHARE`] of [`process_memory_bound`].
pub fn default_max_memory_bytes() -> Option<(u64, &'static str)> {
    process_memory_bound().map(|(b, from)| ((b as f64 * DEFAULT_MEMORY_SHARE) as u64, from))
}

fn meminfo_total() -> Option<u64> {
    let text = fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// The cgroup limit: v2 `memory.max` of the cgroup `/proc/self/cgroup` names (`0::/path`),
/// else v1's `memory.limit_in_bytes`; `max` or the v1 "unlimited" value (near `i64::MAX`) is
/// no limit.
fn cgroup_limit() -> Option<u64> {
    let own = fs::read_to_string("/proc/self/cgroup").ok();
    let v2_path = own
        .as_deref()
        .and_then(|t| t.lines().find_map(|l| l.strip_prefix("0::")))
        .map(|p| format!("/sys/fs/cgroup{}/memory.max", p.trim_end_matches('/')));
    let candidates = v2_path.into_iter().chain([
        "/sys/fs/cgroup/memory.max".to_string(),
        "/sys/fs/cgroup/memory/memory.limit_in_bytes".to_string(),
    ]);
    candidates
        .filter_map(|path| fs::read_to_string(path).ok())
        .find_map(|text| parse_limit(&text))
}

fn parse_limit(text: &str) -> Option<u64> {
    let value: u64 = text.trim().parse().ok()?;
    (value < (1 << 62)).then_some(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_parse_and_unlimited_is_none() {
        assert_eq!(parse_limit("1073741824\n"), Some(1 << 30));
        assert_eq!(parse_limit("max\n"), None);
        assert_eq!(parse_limit("9223372036854771712"), None);
    }

    #[test]
    fn this_machine_has_a_bound() {
        let (bytes, _) = process_memory_bound().expect("Linux has /proc/meminfo");
        assert!(bytes > 1 << 26, "{bytes}");
    }
}
