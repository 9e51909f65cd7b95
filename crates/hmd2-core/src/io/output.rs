//! Output safety (docs/design.md §8): an output is checked before any work, then written to a
//! temporary file in its own folder and renamed over the target, so a failed or interrupted run
//! never leaves a partial file and never destroys a previous good result.
//!
//! [`check_output`] refuses, before the computation starts:
//! - a path that is an input of the run, or lies inside an input folder (a recording);
//! - a folder, FIFO, socket or device;
//! - an existing file, unless the caller says it may be replaced (`--force` in the CLI).
//!
//! [`write_atomic`] then writes it. Companion files (a `.json` next to an `.npz`) are outputs of
//! their own and go through the same two calls.
//!
//! ```
//! use std::io::Write;
//! use hmd2_core::io::output::{check_output, write_atomic, OutputError};
//! let dir = tempfile::tempdir().unwrap();
//! let out = dir.path().join("body.json");
//! check_output(&out, &[], false).unwrap();
//! write_atomic(&out, |w| w.write_all(b"{}")).unwrap();
//! // A second run refuses to replace it unless told to.
//! assert!(matches!(check_output(&out, &[], false), Err(OutputError::Exists { .. })));
//! check_output(&out, &[], true).unwrap();
//! ```

use std::fs::{self, File, OpenOptions};
use std::io::{self, BufWriter};
use std::path::{Component, Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Why an output path was refused or could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The file exists and replacing it was not allowed.
    #[error("{path}: the output exists; pass --force to replace it")]
    Exists {
        /// The output path.
        path: PathBuf,
    },
    /// The output is one of the run's inputs.
    #[error("{path}: the output is an input of this run ({input}); choose another path")]
    IsInput {
        /// The output path.
        path: PathBuf,
        /// The input it names.
        input: PathBuf,
    },
    /// The output lies inside an input folder (it would change a recording).
    #[error("{path}: the output lies inside the input folder {input}; write it elsewhere")]
    InsideInput {
        /// The output path.
        path: PathBuf,
        /// The input folder.
        input: PathBuf,
    },
    /// The output path names something that is not a regular file.
    #[error("{path}: the output is {what}, not a file")]
    NotAFile {
        /// The output path.
        path: PathBuf,
        /// What it is ("a folder", "a FIFO", …).
        what: &'static str,
    },
    /// A folder on the output's path is a file, so the output's folder cannot be made.
    #[error("{path}: {dir} is not a folder")]
    FolderIsFile {
        /// The output path.
        path: PathBuf,
        /// The ancestor that is not a folder.
        dir: PathBuf,
    },
    /// Creating, writing or renaming the file failed.
    #[error("{path}: {source}")]
    Io {
        /// The output path.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: io::Error,
    },
}

/// Two spellings of `p` as an absolute, normalised path: with every symbolic link of its existing
/// prefix resolved, and with only its folder's resolved (the link itself kept). An output matches
/// an input when any spelling of one equals or lies inside any spelling of the other, so
/// `a/../b`, `./b`, a link to `b` and a file reached through a linked folder all compare equal.
fn spellings(p: &Path) -> [PathBuf; 2] {
    let abs = if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir().map(|d| d.join(p)).unwrap_or_else(|_| p.to_path_buf())
    };
    let abs = normalise(&abs);
    let parent_only = match (abs.parent(), abs.file_name()) {
        (Some(parent), Some(name)) => resolve_existing_prefix(parent).join(name),
        _ => abs.clone(),
    };
    [resolve_existing_prefix(&abs), parent_only]
}

/// Canonicalises the longest existing ancestor of `abs` and appends the rest lexically.
fn resolve_existing_prefix(abs: &Path) -> PathBuf {
    let mut existing = abs;
    let mut rest: Vec<&std::ffi::OsStr> = Vec::new();
    loop {
        if let Ok(c) = existing.canonicalize() {
            let mut out = c;
            for part in rest.iter().rev() {
                out.push(part);
            }
            return normalise(&out);
        }
        match (existing.parent(), existing.file_name()) {
            (Some(parent), Some(name)) => {
                rest.push(name);
                existing = parent;
            }
            _ => return abs.to_path_buf(),
        }
    }
}

fn normalise(p: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            other => out.push(other.as_os_str()),
        }
    }
    out
}

/// Checks `path` as an output of a run whose inputs are `inputs` (files or folders), before the
/// run does any work. `overwrite`: an existing regular file may be replaced.
pub fn check_output(path: &Path, inputs: &[&Path], overwrite: bool) -> Result<(), OutputError> {
    let targets = spellings(path);
    for input in inputs {
        let sources = spellings(input);
        let same = targets.iter().any(|t| sources.contains(t));
        if same {
            return Err(OutputError::IsInput { path: path.to_path_buf(), input: input.to_path_buf() });
        }
        let inside = input.is_dir() && targets.iter().any(|t| sources.iter().any(|s| t.starts_with(s)));
        if inside {
            return Err(OutputError::InsideInput { path: path.to_path_buf(), input: input.to_path_buf() });
        }
    }
    match fs::metadata(path) {
        Ok(meta) => {
            let kind = file_kind(&meta);
            if let Some(what) = kind {
                return Err(OutputError::NotAFile { path: path.to_path_buf(), what });
            }
            if !overwrite {
                return Err(OutputError::Exists { path: path.to_path_buf() });
            }
        }
        // Absent, or a file stands where a folder should be (checked below).
        Err(e) if matches!(e.kind(), io::ErrorKind::NotFound | io::ErrorKind::NotADirectory) => {}
        Err(e) => return Err(OutputError::Io { path: path.to_path_buf(), source: e }),
    }
    // A missing folder is made by `write_atomic`; an ancestor that is a file cannot be.
    let mut dir = folder_of(path);
    loop {
        match fs::metadata(&dir) {
            Ok(m) if m.is_dir() => return Ok(()),
            Ok(_) => return Err(OutputError::FolderIsFile { path: path.to_path_buf(), dir }),
            Err(_) => match dir.parent() {
                Some(p) if !p.as_os_str().is_empty() => dir = p.to_path_buf(),
                _ => return Ok(()),
            },
        }
    }
}

/// `None` for a regular file, else what the path is.
fn file_kind(meta: &fs::Metadata) -> Option<&'static str> {
    let ft = meta.file_type();
    if ft.is_file() {
        return None;
    }
    if ft.is_dir() {
        return Some("a folder");
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if ft.is_fifo() {
            return Some("a FIFO");
        }
        if ft.is_socket() {
            return Some("a socket");
        }
        if ft.is_block_device() || ft.is_char_device() {
            return Some("a device");
        }
    }
    Some("not a regular file")
}

fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Writes `path` through `write`: into a new temporary file beside it, flushed and synced, then
/// renamed over `path`. Missing folders are made. On any error the temporary file is removed and
/// `path` is untouched.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>,
) -> Result<(), OutputError> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let io_err = |source| OutputError::Io { path: path.to_path_buf(), source };
    let name = path.file_name().ok_or_else(|| OutputError::NotAFile { path: path.to_path_buf(), what: "a folder" })?;
    let tmp = folder_of(path).join(format!(
        ".{}.tmp-{}-{}",
        name.to_string_lossy(),
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    fs::create_dir_all(folder_of(path)).map_err(io_err)?;
    let file = OpenOptions::new().write(true).create_new(true).open(&tmp).map_err(io_err)?;
    let result = (|| {
        let mut w = BufWriter::with_capacity(1 << 16, file);
        write(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        drop(file);
        fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ignored_cleanup_error = fs::remove_file(&tmp); // the write error is the one to report
        return Err(io_err(e));
    }
    Ok(())
}

/// [`write_atomic`] for hmd2-core's own writers, with the error as a [`crate::Error`].
pub(crate) fn atomic(path: &Path, write: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>) -> crate::Result<()> {
    write_atomic(path, write).map_err(|e| match e {
        OutputError::Io { path, source } => crate::Error::io(path, source),
        other => crate::Error::io(path, io::Error::other(other.to_string())),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn refuses_inputs_their_folders_and_existing_files() {
        let dir = tempfile::tempdir().unwrap();
        let seq = dir.path().join("seq");
        fs::create_dir_all(seq.join("trajectory")).unwrap();
        let traj = seq.join("trajectory/closed_loop_trajectory.csv");
        fs::write(&traj, "x").unwrap();
        // The input itself, spelled another way.
        let other_spelling = seq.join("trajectory/../trajectory/./closed_loop_trajectory.csv");
        assert!(matches!(check_output(&other_spelling, &[&traj], true), Err(OutputError::IsInput { .. })));
        // A new file inside the input recording.
        let inside = seq.join("trajectory/summary.npz");
        assert!(matches!(check_output(&inside, &[&seq], true), Err(OutputError::InsideInput { .. })));
        // A folder.
        assert!(matches!(check_output(dir.path(), &[], true), Err(OutputError::NotAFile { .. })));
        // A missing folder is fine (it is made); a file where a folder should be is not.
        let nested = dir.path().join("no/such/dir/x.glb");
        check_output(&nested, &[], false).unwrap();
        write_atomic(&nested, |w| w.write_all(b"x")).unwrap();
        let under_file = seq.join("trajectory/closed_loop_trajectory.csv/x.glb");
        assert!(matches!(check_output(&under_file, &[], false), Err(OutputError::FolderIsFile { .. })));
        // An existing file: refused, unless overwrite.
        let out = dir.path().join("out.glb");
        fs::write(&out, "old").unwrap();
        assert!(matches!(check_output(&out, &[&seq], false), Err(OutputError::Exists { .. })));
        check_output(&out, &[&seq], true).unwrap();
        // Beside the input folder (same prefix, other name) is fine.
        let beside = dir.path().join("seq-out.glb");
        check_output(&beside, &[&seq], false).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn sees_through_symbolic_links() {
        let dir = tempfile::tempdir().unwrap();
        let real = dir.path().join("real");
        fs::create_dir_all(real.join("trajectory")).unwrap();
        fs::write(real.join("trajectory/t.csv"), "x").unwrap();
        // A sequence folder whose file is a link to the real one, and a link to the whole folder.
        let linked = dir.path().join("linked");
        fs::create_dir_all(linked.join("trajectory")).unwrap();
        std::os::unix::fs::symlink(real.join("trajectory/t.csv"), linked.join("trajectory/t.csv")).unwrap();
        let alias = dir.path().join("alias");
        std::os::unix::fs::symlink(&real, &alias).unwrap();
        let is_refused = |out: &Path, input: &Path| check_output(out, &[input], true).is_err();
        assert!(is_refused(&linked.join("trajectory/t.csv"), &linked), "a link inside the input folder");
        assert!(is_refused(&linked.join("trajectory/t.csv"), &real.join("trajectory/t.csv")), "a link to the input");
        assert!(is_refused(&alias.join("trajectory/new.npy"), &real), "inside the input through a linked folder");
        assert!(is_refused(&real.join("trajectory/new.npy"), &alias), "inside an input given as a link");
    }

    #[cfg(unix)]
    #[test]
    fn refuses_a_fifo_up_front() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("pipe");
        let status = std::process::Command::new("mkfifo").arg(&fifo).status();
        if !status.map(|s| s.success()).unwrap_or(false) {
            eprintln!("mkfifo unavailable; FIFO case not exercised");
            return;
        }
        assert!(matches!(check_output(&fifo, &[], true), Err(OutputError::NotAFile { what: "a FIFO", .. })));
    }

    #[test]
    fn a_failed_write_leaves_the_old_file_and_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("report.json");
        fs::write(&out, "good").unwrap();
        let err = write_atomic(&out, |w| {
            w.write_all(b"partial")?;
            Err(io::Error::other("disk full"))
        })
        .unwrap_err();
        assert!(err.to_string().contains("report.json"), "{err}");
        assert_eq!(fs::read_to_string(&out).unwrap(), "good");
        let names: Vec<_> = fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 1, "temporary left behind: {names:?}");
        write_atomic(&out, |w| w.write_all(b"new")).unwrap();
        assert_eq!(fs::read_to_string(&out).unwrap(), "new");
    }
}
