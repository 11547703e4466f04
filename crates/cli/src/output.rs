//! What every command shares: the global flags and writing to stdout without panicking on a
//! closed pipe.

use std::fmt::Display;
use std::io::Write;
use std::path::{Path, PathBuf};

use topomap_traits::{Error, ErrorKind, Result};

/// The global flags of a run.
#[derive(Debug, Clone, Copy, Default)]
pub struct Ctx {
    /// Print one JSON object on stdout instead of human text.
    pub json: bool,
    /// No progress bars.
    pub quiet: bool,
}

impl Ctx {
    /// Prints one line of human text (nothing with `--json`), flushed at once so that a reader of
    /// the pipe sees it immediately. Write errors (a closed pipe) are ignored.
    pub fn say(&self, line: impl Display) {
        if !self.json {
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "{line}");
            let _ = out.flush();
        }
    }
}

/// Prints `value` as one line of JSON on stdout (write errors ignored).
pub fn print_json(value: &serde_json::Value) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{value}");
    let _ = out.flush();
}

/// The machine-readable form of an error: `{"error": {"kind": …, "message": …, "input": …}}`
/// (`kind` a snake_case [`ErrorKind::name`](topomap_traits::ErrorKind::name) or `"usage"` for a
/// command-line usage error; `input` the bad input when the error names one, else null).
pub fn error_json(kind: &str, message: &str, input: Option<&str>) -> serde_json::Value {
    serde_json::json!({"error": {"kind": kind, "message": message, "input": input}})
}

/// Prints `topomap: error: <message>` on stderr (write errors ignored).
pub fn print_error(message: impl Display) {
    let mut err = std::io::stderr().lock();
    let _ = writeln!(err, "topomap: error: {message}");
}

/// Writes `bytes` to `path` whole or not at all: into a temporary file beside it (same folder, so
/// the same file system), synced, then renamed over `path`. A kill or a full disk leaves the old
/// file (or none) and at most the temporary file, never a truncated `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::other("not a file name"))?;
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".tmp-{}", std::process::id()));
    let tmp = path.with_file_name(tmp_name);
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// What an output file holds, for [`check_output`]: an existing file is overwritten only when it
/// already holds this kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputKind {
    /// An SVG picture (`<svg` or `<?xml` near the start).
    Svg,
}

impl OutputKind {
    fn name(self) -> &'static str {
        match self {
            OutputKind::Svg => "an SVG picture",
        }
    }

    /// Whether the start of a file looks like this kind.
    fn matches(self, head: &[u8]) -> bool {
        let text = String::from_utf8_lossy(head);
        match self {
            OutputKind::Svg => {
                let t = text.trim_start_matches('\u{feff}').trim_start();
                t.starts_with("<?xml") || t.starts_with("<svg") || t.starts_with("<!--")
            }
        }
    }
}

/// The identity of an existing file (device and inode), so that two spellings of one file
/// (`./m.sqlite`, a symlink, a hard link) are seen as one.
fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
        _ => false,
    }
}

/// Checks that the folder a new file `path` goes into exists (`.` for a bare file name).
///
/// Errors: `NotFound` as `"<label>: folder … does not exist (create it first)"`, with `path` as
/// the input.
pub fn check_folder_of(label: &str, path: &Path) -> Result<()> {
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if parent.is_dir() {
        return Ok(());
    }
    Err(Error::new(
        ErrorKind::NotFound,
        format!(
            "{label}: folder {} does not exist (create it first)",
            parent.display()
        ),
    )
    .with_input(path.display().to_string()))
}

/// Checks an output path before any work: it must not be one of the command's `inputs` (the map,
/// an image, a truth file — the same file under any name), not a folder, in an existing folder,
/// and an existing file there is overwritten only if it already holds `kind` (or with `force`).
///
/// `flag` names the option (`--svg`) in messages. Errors: `InvalidParameter` naming the path and
/// what it is.
pub fn check_output(
    flag: &str,
    out: &Path,
    kind: OutputKind,
    inputs: &[(&str, &Path)],
    force: bool,
) -> Result<()> {
    let shown = out.display().to_string();
    let bad = |msg: String| Err(Error::invalid(msg).with_input(shown.clone()));
    for (what, input) in inputs {
        if same_file(out, input) {
            return bad(format!(
                "{flag} {shown} is the {what} this command reads ({}); refusing to write onto \
                 an input — choose another output file",
                input.display()
            ));
        }
    }
    if out.is_dir() {
        return bad(format!("{flag} {shown} is a folder, not a file"));
    }
    check_folder_of(&format!("{flag} {shown}"), out)?;
    if out.exists() && !force {
        let mut head = vec![0u8; 512];
        let n = std::fs::File::open(out)
            .and_then(|mut f| std::io::Read::read(&mut f, &mut head))
            .unwrap_or(0);
        head.truncate(n);
        // An empty file holds nothing to lose.
        if n > 0 && !kind.matches(&head) {
            return bad(format!(
                "{flag} {shown} exists and is not {}; refusing to overwrite it (pass --force to \
                 replace it anyway)",
                kind.name()
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outputs_never_land_on_inputs_or_foreign_files() {
        let dir = std::env::temp_dir().join(format!("topomap-output-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let map = dir.join("m.sqlite");
        std::fs::write(&map, b"SQLite format 3\0").unwrap();
        let svg = dir.join("g.svg");
        std::fs::write(&svg, b"<?xml version=\"1.0\"?><svg/>").unwrap();
        let inputs = [("map", map.as_path())];
        // The map under another spelling is still the map.
        let other_name = dir.join(".").join("m.sqlite");
        let e = check_output("--svg", &other_name, OutputKind::Svg, &inputs, true).unwrap_err();
        assert!(e.message().contains("is the map"), "{e}");
        // A foreign file needs --force; an SVG or a new file does not.
        let e = check_output("--svg", &map, OutputKind::Svg, &[], false).unwrap_err();
        assert!(e.message().contains("--force"), "{e}");
        check_output("--svg", &map, OutputKind::Svg, &[], true).unwrap();
        check_output("--svg", &svg, OutputKind::Svg, &inputs, false).unwrap();
        check_output(
            "--svg",
            &dir.join("new.svg"),
            OutputKind::Svg,
            &inputs,
            false,
        )
        .unwrap();
        let e = check_output("--svg", &dir, OutputKind::Svg, &inputs, false).unwrap_err();
        assert!(e.message().contains("folder"), "{e}");
        let e =
            check_output("--svg", &dir.join("no/x.svg"), OutputKind::Svg, &[], false).unwrap_err();
        assert!(e.message().contains("does not exist"), "{e}");
        // Atomic writes replace the whole file and leave no temporary behind.
        write_atomic(&svg, b"<svg>new</svg>").unwrap();
        assert_eq!(std::fs::read(&svg).unwrap(), b"<svg>new</svg>");
        let left: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
            .collect();
        assert!(left.is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
