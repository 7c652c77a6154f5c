//! What every `bench` command prints beside wall time, so that a timing survives a busy machine:
//! CPU time (user + system) and the load average.

/// User + system CPU seconds of a process so far, from `/proc/<pid>/stat` (Linux; clock ticks of
/// 100 Hz, the `USER_HZ` of every Linux architecture); `None` elsewhere.
pub fn cpu_s(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which may hold spaces) start at the state, field 3.
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// This process's CPU seconds so far (every thread), or NaN where unknown.
pub fn own_cpu_s() -> f64 {
    cpu_s(std::process::id()).unwrap_or(f64::NAN)
}

/// The 1, 5 and 15 minute load averages as `/proc/loadavg` gives them ("?" elsewhere).
pub fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|l| l.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".to_owned())
}
