//! Every type that crosses a process boundary (files read or written, JSON printed for scripts):
//! the wire and file formats are visible here and nowhere else.

pub mod campaign;
pub mod diagnosis;
pub mod grid_file;
pub mod queue;
pub mod route_file;
pub mod sim_summary;
pub mod solve_summary;
pub mod study;
pub mod trajectory;
pub mod units;
pub mod vehicle_file;

/// A YAML reading error as one message for a user: the problem and its line and column, then a
/// snippet headed by `file` (not `<input>`), with no parser-library advice in it.
pub fn yaml_error(err: &serde_saphyr::Error, file: &str) -> String {
    let formatter = serde_saphyr::UserMessageFormatter;
    let mut options = serde_saphyr::RenderOptions::new(&formatter);
    options.source_name = Some(file);
    let text = err.render_with_options(options);
    // The message comes under the caller's own "error:" (and the file already named before it).
    text.strip_prefix("error: ").unwrap_or(&text).to_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_yaml_error_names_the_file_and_gives_no_library_advice() {
        let text = "name: x\nlength_m: 1\nlength_m: 2\n";
        let err = serde_saphyr::from_str::<route_file::RouteFile>(text).unwrap_err();
        let message = super::yaml_error(&err, "routes/r.yaml");
        assert!(message.contains("routes/r.yaml:3:1"), "{message}");
        assert!(message.contains("length_m"), "{message}");
        for absent in ["<input>", "DuplicateKeyPolicy", "Options", "error:"] {
            assert!(!message.contains(absent), "`{absent}` in {message}");
        }
    }
}
