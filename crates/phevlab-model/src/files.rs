//! Where the files a spec names come from. A campaign, a vehicle file or a week manifest names
//! other files by relative path (`vehicle: vehicles/van.yaml`, `fuel_map: {csv: fuel.csv}`,
//! `route: routes/h2w.yaml`); every reader in this crate asks a [`FileSource`] for them by a
//! *logical* path (the name as written, joined lexically onto the folder of the file that named
//! it, see [`join`]), so the same parsing code runs
//!
//! - on the user's disk ([`Disk`]: the command line, `phevlab run --in-process`),
//! - on the files sent with a submission ([`Bundle`]: the coordinator and every worker, which
//!   open no path a client wrote), and
//! - recording what it read ([`Recorder`]: the client builds the bundle it sends by parsing the
//!   campaign once against its disk, so the bundle holds exactly the files the spec needs).
//!
//! Errors are `std::io::Error`s so that every file error of the crate keeps its one shape
//! (`<file>: cannot read: <why>`).

use std::collections::BTreeMap;
use std::io::{self, Read as _};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The largest file a spec may name, bytes (a measured map or a long SUMO route is well under).
pub const MAX_FILE_BYTES: u64 = 16 << 20;

/// The largest recording `diagnose` reads, bytes (a day of 10 Hz logging is about 130 MB).
pub const MAX_RECORDING_BYTES: u64 = 512 << 20;

/// The largest SUMO network or FCD export `route import-sumo` reads, bytes.
pub const MAX_SUMO_BYTES: u64 = 2 << 30;

/// Reads the files a spec names, by logical path.
pub trait FileSource: Sync {
    /// The text of the file at `path` (a logical path: see [`join`]).
    fn read(&self, path: &str) -> io::Result<String>;
}

/// The folder part of a logical path (`""` for a bare name).
pub fn parent(path: &str) -> &str {
    match path.rfind('/') {
        Some(i) => &path[..i],
        None => "",
    }
}

/// `relative` joined onto the folder `base`, normalised lexically: `.` dropped, `a/..` removed,
/// `\` read as `/`. An absolute `relative` stands alone. The result is a name, not a path on any
/// disk: only [`Disk`] ever turns it into one.
pub fn join(base: &str, relative: &str) -> String {
    let relative = relative.replace('\\', "/");
    let absolute = relative.starts_with('/');
    let joined = if absolute || base.is_empty() {
        relative
    } else {
        format!("{}/{relative}", base.replace('\\', "/"))
    };
    let rooted = joined.starts_with('/');
    let mut parts: Vec<&str> = Vec::new();
    for part in joined.split('/') {
        match part {
            "" | "." => {}
            ".." => match parts.last() {
                Some(&last) if last != ".." => {
                    parts.pop();
                }
                _ if rooted => {}
                _ => parts.push(".."),
            },
            other => parts.push(other),
        }
    }
    let body = parts.join("/");
    if rooted {
        format!("/{body}")
    } else {
        body
    }
}

/// Files on this machine's disk, logical paths taken relative to `root`. Only regular files are
/// read (no devices, FIFOs or `/proc` streams that never end), at most [`MAX_FILE_BYTES`] each.
#[derive(Debug, Clone)]
pub struct Disk {
    root: PathBuf,
}

impl Disk {
    /// Logical paths relative to the working folder (absolute ones as they are).
    pub fn here() -> Disk {
        Disk {
            root: PathBuf::new(),
        }
    }

    /// Logical paths relative to `root`.
    pub fn rooted(root: &Path) -> Disk {
        Disk {
            root: root.to_path_buf(),
        }
    }

    /// The disk path of a logical path.
    pub fn path_of(&self, path: &str) -> PathBuf {
        if path.starts_with('/') || self.root.as_os_str().is_empty() {
            PathBuf::from(path)
        } else {
            self.root.join(path)
        }
    }
}

impl FileSource for Disk {
    fn read(&self, path: &str) -> io::Result<String> {
        read_regular_file(&self.path_of(path))
    }
}

/// Reads a regular file of at most [`MAX_FILE_BYTES`] as UTF-8 text.
pub fn read_regular_file(path: &Path) -> io::Result<String> {
    read_regular_file_max(path, MAX_FILE_BYTES)
}

/// The one guarded reader of every file a user names (specs, vehicles, routes, cycles, grids,
/// recordings, plans, SUMO exports): regular files only, decided before anything can block (a
/// FIFO, a device such as `/dev/zero`, a socket, `/proc` streams that never end, a folder, or a
/// symlink to any of these is refused without opening it for reading), and at most `max_bytes`
/// read, however the file grows while it is read. Errors say which of these it was.
pub fn read_regular_file_max(path: &Path, max_bytes: u64) -> io::Result<String> {
    let bytes = read_regular_bytes(path, max_bytes)?;
    String::from_utf8(bytes)
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, format!("not UTF-8 text: {e}")))
}

/// [`read_regular_file_max`] without the UTF-8 check.
pub fn read_regular_bytes(path: &Path, max_bytes: u64) -> io::Result<Vec<u8>> {
    // `stat` follows symlinks and never blocks: a FIFO or a device is refused before `open`,
    // which would wait for a writer on a FIFO.
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(not_regular(&meta));
    }
    if meta.len() > max_bytes {
        return Err(too_large(meta.len(), max_bytes));
    }
    // Opened without blocking in case the path was swapped for a FIFO since the `stat`; the
    // open file is checked again, so what is read is the regular file that was checked.
    let file = open_nonblocking(path)?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(not_regular(&meta));
    }
    // The size can change under us (a growing log): never read past the limit.
    let mut bytes = Vec::new();
    file.take(max_bytes + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_large(bytes.len() as u64, max_bytes));
    }
    Ok(bytes)
}

#[cfg(unix)]
fn open_nonblocking(path: &Path) -> io::Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt as _;
    std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
}

#[cfg(not(unix))]
fn open_nonblocking(path: &Path) -> io::Result<std::fs::File> {
    std::fs::File::open(path)
}

fn not_regular(meta: &std::fs::Metadata) -> io::Error {
    let what = if meta.is_dir() {
        "a folder"
    } else {
        kind_of_special(meta)
    };
    io::Error::new(
        io::ErrorKind::InvalidInput,
        format!("not a regular file ({what}; devices, FIFOs, sockets and folders are not read)"),
    )
}

#[cfg(unix)]
fn kind_of_special(meta: &std::fs::Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt as _;
    let t = meta.file_type();
    if t.is_fifo() {
        "a FIFO"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "a special file"
    }
}

#[cfg(not(unix))]
fn kind_of_special(_meta: &std::fs::Metadata) -> &'static str {
    "a special file"
}

fn too_large(bytes: u64, max_bytes: u64) -> io::Error {
    io::Error::new(
        io::ErrorKind::FileTooLarge,
        format!("{bytes} bytes is over the limit of {max_bytes} bytes"),
    )
}

/// The files sent with a submission, by logical path. Reading a name that is not in it is an
/// error; no disk is ever touched.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Bundle {
    pub files: BTreeMap<String, String>,
}

impl Bundle {
    pub fn new(files: BTreeMap<String, String>) -> Bundle {
        Bundle { files }
    }
}

impl FileSource for Bundle {
    fn read(&self, path: &str) -> io::Result<String> {
        self.files.get(path).cloned().ok_or_else(|| {
            let sent: Vec<&str> = self.files.keys().map(String::as_str).collect();
            io::Error::new(
                io::ErrorKind::NotFound,
                if sent.is_empty() {
                    "not among the files sent with the campaign (none were sent: submit with \
                     `phevlab submit`, which sends every file the spec names)"
                        .to_owned()
                } else {
                    format!(
                        "not among the files sent with the campaign (sent: {})",
                        sent.join(", ")
                    )
                },
            )
        })
    }
}

/// Reads through another source and keeps every file read, by logical path: the bundle a
/// client sends.
#[derive(Debug)]
pub struct Recorder<'a, S: FileSource> {
    inner: &'a S,
    seen: Mutex<BTreeMap<String, String>>,
}

impl<'a, S: FileSource> Recorder<'a, S> {
    pub fn new(inner: &'a S) -> Self {
        Recorder {
            inner,
            seen: Mutex::new(BTreeMap::new()),
        }
    }

    /// Everything read so far.
    pub fn into_bundle(self) -> Bundle {
        Bundle::new(
            self.seen
                .into_inner()
                .unwrap_or_else(std::sync::PoisonError::into_inner),
        )
    }
}

impl<S: FileSource> FileSource for Recorder<'_, S> {
    fn read(&self, path: &str) -> io::Result<String> {
        let text = self.inner.read(path)?;
        self.seen
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .insert(path.to_owned(), text.clone());
        Ok(text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn join_normalises_lexically_and_keeps_what_climbs_above_the_base() {
        assert_eq!(join("", "van.yaml"), "van.yaml");
        assert_eq!(
            join("campaigns", "vehicles/van.yaml"),
            "campaigns/vehicles/van.yaml"
        );
        assert_eq!(join("a/b", "../c.csv"), "a/c.csv");
        assert_eq!(join("a", "../../c.csv"), "../c.csv");
        assert_eq!(join("a", "./x/./y.csv"), "a/x/y.csv");
        assert_eq!(join("a", "/etc/hostname"), "/etc/hostname");
        assert_eq!(join("a", "/../../etc/hostname"), "/etc/hostname");
        assert_eq!(join("a", "x\\y.csv"), "a/x/y.csv");
        assert_eq!(parent("a/b/c.yaml"), "a/b");
        assert_eq!(parent("c.yaml"), "");
    }

    #[test]
    fn a_bundle_answers_only_what_was_sent() {
        let bundle = Bundle::new(BTreeMap::from([("v.yaml".to_owned(), "x".to_owned())]));
        assert_eq!(bundle.read("v.yaml").unwrap(), "x");
        let err = bundle.read("/etc/hostname").unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::NotFound);
        assert!(err.to_string().contains("sent: v.yaml"), "{err}");
    }

    #[test]
    fn the_disk_reads_regular_files_only_and_within_the_limit() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("a.txt"), "hello").unwrap();
        let disk = Disk::rooted(dir.path());
        assert_eq!(disk.read("a.txt").unwrap(), "hello");
        let folder = disk.read(".").unwrap_err();
        assert!(folder.to_string().contains("regular"), "{folder}");
        if Path::new("/dev/zero").exists() {
            let dev = Disk::here().read("/dev/zero").unwrap_err();
            assert_eq!(dev.kind(), io::ErrorKind::InvalidInput, "{dev}");
        }
    }

    #[test]
    fn a_recorder_keeps_what_it_read_by_logical_path() {
        let bundle = Bundle::new(BTreeMap::from([
            ("a".to_owned(), "1".to_owned()),
            ("b".to_owned(), "2".to_owned()),
        ]));
        let recorder = Recorder::new(&bundle);
        recorder.read("b").unwrap();
        assert!(recorder.read("c").is_err());
        let got = recorder.into_bundle();
        assert_eq!(got.files.keys().collect::<Vec<_>>(), ["b"]);
    }
}
