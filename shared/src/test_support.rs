//! Helpers shared by the unit tests of several modules.

/// The shipped vehicle file with the `value:` of the scalar at `path` (keys from the top, e.g.
/// `battery.soc_min`) replaced by `value`.
pub(crate) fn vehicle_yaml_with(path: &str, value: f64) -> String {
    let text = crate::vehicle::PACIFICA_HYBRID_YAML;
    let target: Vec<&str> = path.split('.').collect();
    let mut stack: Vec<(usize, String)> = Vec::new();
    let mut out = String::new();
    let mut hits = 0;
    for line in text.lines() {
        let indent = line.len() - line.trim_start().len();
        let trimmed = line.trim_start();
        let key = trimmed.split(':').next().unwrap_or("");
        let is_key = !trimmed.starts_with('#')
            && !trimmed.starts_with('-')
            && trimmed.contains(':')
            && key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
            && !key.is_empty();
        if is_key {
            while stack.last().is_some_and(|(i, _)| *i >= indent) {
                stack.pop();
            }
            stack.push((indent, key.to_owned()));
            let here: Vec<&str> = stack.iter().map(|(_, k)| k.as_str()).collect();
            if here == target {
                let start = line.find("value: ").expect("a scalar line") + "value: ".len();
                let end = start + line[start..].find(',').expect("value, unit");
                out.push_str(&format!("{}{value}{}\n", &line[..start], &line[end..]));
                hits += 1;
                continue;
            }
        }
        out.push_str(line);
        out.push('\n');
    }
    assert_eq!(hits, 1, "{path} occurs {hits} times in the vehicle file");
    out
}
