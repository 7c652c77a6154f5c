//! How much memory this worker may give one job, and how much it holds now: the budget a job's
//! estimate (`Campaign::resources`) is checked against before it starts, and the figure each
//! heartbeat reports so that a lease that runs out says whether the worker was near its limit.

/// The share of the memory found free that one job may take by default.
const SHARE: f64 = 0.8;

/// What the machine leaves this process, bytes: the least of the memory the kernel counts as
/// available, the cgroup's limit (containers, Slurm, systemd) and the address-space limit
/// (`ulimit -v`, less what threads and the allocator reserve), times [`SHARE`]; `u64::MAX` where
/// none of them is known.
pub fn default_job_budget() -> u64 {
    let mut least = u64::MAX;
    if let Some(available) = meminfo_available() {
        least = least.min(available);
    }
    if let Some(cgroup) = cgroup_limit() {
        least = least.min(cgroup);
    }
    if let Some(address_space) = address_space_limit() {
        // Thread stacks and malloc's per-thread arenas are reserved, not used, but count
        // against `ulimit -v`.
        least = least.min(address_space.saturating_sub(1 << 30) / 2);
    }
    if least == u64::MAX {
        return least;
    }
    (least as f64 * SHARE) as u64
}

/// `MemAvailable` of /proc/meminfo, bytes.
fn meminfo_available() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib.saturating_mul(1024))
}

/// The cgroup v2 memory limit of this process, bytes ("max" is none).
fn cgroup_limit() -> Option<u64> {
    let text = std::fs::read_to_string("/sys/fs/cgroup/memory.max").ok()?;
    text.trim().parse().ok()
}

#[cfg(unix)]
fn address_space_limit() -> Option<u64> {
    rustix::process::getrlimit(rustix::process::Resource::As).current
}

#[cfg(not(unix))]
fn address_space_limit() -> Option<u64> {
    None
}

/// This process's resident memory now, bytes (None where the system does not say).
pub fn resident_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = text.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages.saturating_mul(page_size()))
}

#[cfg(unix)]
fn page_size() -> u64 {
    rustix::param::page_size() as u64
}

#[cfg(not(unix))]
fn page_size() -> u64 {
    4096
}

/// Bytes as MiB, rounded up, for messages.
pub fn mib(bytes: u64) -> u64 {
    bytes.div_ceil(1 << 20)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_running_process_has_resident_memory_and_a_budget() {
        if std::path::Path::new("/proc/self/statm").exists() {
            let rss = resident_bytes().expect("statm");
            assert!(rss > 1 << 20, "{rss}");
            assert!(default_job_budget() > 0);
        }
        assert_eq!(mib(1), 1);
        assert_eq!(mib(1 << 20), 1);
    }
}
