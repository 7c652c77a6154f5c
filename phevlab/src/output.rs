//! Output paths, checked before any computation so that no result is lost to a bad flag.
//!
//! Guarantees, for every output flag of every command (`--out`, `--svg`, `--export-problem`, and
//! later outputs should use the same two functions):
//! - the path is checked when the arguments are read: its format is known from its extension
//!   (an unknown one is refused, naming the formats the flag writes), a missing parent folder is
//!   created, and a temporary file is opened beside the target, so a folder that cannot be
//!   written fails in the first millisecond, not after the computation;
//! - `-` writes to standard output (in the flag's first format);
//! - the result is written to the temporary file and renamed over the target only when complete:
//!   a failed run leaves an existing file as it was and no partial file behind.
//!
//! Standard output itself goes through [`say!`](crate::say), which returns the write error instead
//! of panicking, so `phevlab … | head` ends quietly where the write fails (see `main`).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

/// `writeln!` to standard output that returns the error (a closed pipe) instead of panicking.
#[macro_export]
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($arg)*)?
    }};
}

/// A format an output flag can write, chosen by the file's extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Csv,
    Json,
    Svg,
}

impl Format {
    fn extension(self) -> &'static str {
        match self {
            Format::Csv => "csv",
            Format::Json => "json",
            Format::Svg => "svg",
        }
    }
}

/// Where a checked output goes.
#[derive(Debug)]
enum Sink {
    Stdout,
    /// The temporary file beside `path`, renamed over it once written.
    File {
        path: PathBuf,
        temp: tempfile::NamedTempFile,
    },
}

/// An output file checked before the computation; [`OutputFile::write`] delivers it.
#[derive(Debug)]
pub struct OutputFile {
    flag: &'static str,
    format: Format,
    sink: Sink,
}

impl OutputFile {
    /// Checks `path` for `flag` (e.g. `--out`), which writes one of `formats` (the first is used
    /// for `-`, standard output).
    pub fn check(flag: &'static str, path: &Path, formats: &[Format]) -> anyhow::Result<Self> {
        let Some(&default) = formats.first() else {
            bail!("{flag}: no output format")
        };
        if path == Path::new("-") {
            return Ok(OutputFile {
                flag,
                format: default,
                sink: Sink::Stdout,
            });
        }
        let names = formats
            .iter()
            .map(|f| format!(".{}", f.extension()))
            .collect::<Vec<_>>()
            .join(", ");
        let extension = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let Some(format) = formats
            .iter()
            .copied()
            .find(|f| extension.as_deref() == Some(f.extension()))
        else {
            bail!(
                "{flag} {}: unknown file type; the name must end in {names} (or give - for standard output)",
                path.display()
            );
        };
        if path.is_dir() {
            bail!("{flag} {}: is a folder; give a file name", path.display());
        }
        let parent = parent_of(path);
        if let Some(file) = parent.ancestors().find(|a| a.is_file()) {
            bail!(
                "{flag} {}: cannot create its folder: {} is a file",
                path.display(),
                file.display()
            );
        }
        std::fs::create_dir_all(parent)
            .with_context(|| format!("{flag} {}: cannot create its folder", path.display()))?;
        let mut builder = tempfile::Builder::new();
        builder.prefix(".phevlab-").suffix(".partial");
        // A result is an ordinary file (tempfile's default is owner-only).
        #[cfg(unix)]
        builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o644));
        let temp = builder
            .tempfile_in(parent)
            .with_context(|| format!("{flag} {}: cannot write there", path.display()))?;
        Ok(OutputFile {
            flag,
            format,
            sink: Sink::File {
                path: path.to_path_buf(),
                temp,
            },
        })
    }

    pub fn format(&self) -> Format {
        self.format
    }

    /// Whether this output takes standard output (then summaries go to standard error).
    pub fn is_stdout(&self) -> bool {
        matches!(self.sink, Sink::Stdout)
    }

    /// Writes `bytes` and, for a file, renames the temporary file over the target.
    pub fn write(self, bytes: &[u8]) -> anyhow::Result<()> {
        match self.sink {
            Sink::Stdout => {
                let mut out = std::io::stdout().lock();
                out.write_all(bytes)?;
                out.flush()?;
            }
            Sink::File { path, mut temp } => {
                let flag = self.flag;
                temp.write_all(bytes)
                    .and_then(|()| temp.flush())
                    .with_context(|| format!("{flag} {}: writing", path.display()))?;
                temp.persist(&path)
                    .with_context(|| format!("{flag} {}: writing", path.display()))?;
            }
        }
        Ok(())
    }

    /// The target as a user named it.
    pub fn describe(&self) -> String {
        match &self.sink {
            Sink::Stdout => "standard output".into(),
            Sink::File { path, .. } => path.display().to_string(),
        }
    }
}

/// Checks an output folder for `flag` before the computation: created if missing, and writable.
pub fn check_folder(flag: &'static str, path: &Path) -> anyhow::Result<PathBuf> {
    if path == Path::new("-") {
        bail!("{flag}: writes several files, so it needs a folder, not standard output");
    }
    if let Some(file) = path.ancestors().find(|a| a.is_file()) {
        bail!(
            "{flag} {}: {} is a file; give a folder",
            path.display(),
            file.display()
        );
    }
    std::fs::create_dir_all(path)
        .with_context(|| format!("{flag} {}: cannot create the folder", path.display()))?;
    tempfile::tempfile_in(path)
        .with_context(|| format!("{flag} {}: cannot write there", path.display()))?;
    Ok(path.to_path_buf())
}

fn parent_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}
