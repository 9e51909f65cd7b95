//! Readers and writers of the real data formats (docs/design.md §3). Each converts to hmd2's
//! conventions (metres, Z up, glam quaternions) once, at the boundary, and reports bad input as
//! a typed [`crate::Error`] naming the file, the place and the problem.

pub mod aria;
pub mod bvh;
pub mod gltf;
pub mod limits;
pub mod motion_npz;
pub mod mvnx;
pub mod nymeria;
pub mod output;
pub mod xsens;

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use crate::error::{Error, ErrorKind, Location, Result};

/// Opens a regular file for reading ([`open_regular_file`]), transparently gunzipping `*.gz`.
pub fn open_maybe_gz(path: &Path) -> Result<Box<dyn Read>> {
    let f = open_regular_file(path)?;
    let r = BufReader::with_capacity(1 << 16, f);
    if path.extension().is_some_and(|e| e == "gz") {
        Ok(Box::new(flate2::read::MultiGzDecoder::new(r)))
    } else {
        Ok(Box::new(r))
    }
}

/// Opens `path` for reading if it is a regular file (or a link to one). A FIFO, socket, device or
/// folder is refused before it is opened: opening a FIFO blocks until a writer appears, and a
/// device can stream without end.
pub fn open_regular_file(path: &Path) -> Result<File> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if !meta.is_file() {
        let what = if meta.is_dir() { "a folder" } else { "not a regular file (a FIFO, socket or device)" };
        return Err(Error::data(path, Location::Whole, ErrorKind::Syntax, format!("the input is {what}")));
    }
    File::open(path).map_err(|e| Error::io(path, e))
}

/// The body formats [`read_body`] knows, by file name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BodyFormat {
    /// `*.npz`: Nymeria `xdata.npz` ([`nymeria`]).
    NymeriaNpz,
    /// `*.bvh`, `*.bvh.gz` ([`bvh`], default options: centimetres, Y up).
    Bvh,
    /// `*.mvnx`, `*.mvnx.gz` ([`mvnx`]).
    Mvnx,
}

impl BodyFormat {
    /// The format of a file from its name (case-insensitive), `None` when unknown.
    pub fn of(path: &Path) -> Option<Self> {
        let name = path.file_name()?.to_string_lossy().to_ascii_lowercase();
        if name.ends_with(".npz") {
            return Some(BodyFormat::NymeriaNpz);
        }
        let name = name.strip_suffix(".gz").unwrap_or(&name);
        if name.ends_with(".bvh") {
            Some(BodyFormat::Bvh)
        } else if name.ends_with(".mvnx") {
            Some(BodyFormat::Mvnx)
        } else {
            None
        }
    }
}

/// Reads a ground-truth body file by extension: `.npz` (Nymeria xdata), `.bvh`/`.bvh.gz` (BVH with
/// [`bvh::BvhOptions::default`]: cm, Y up), `.mvnx`/`.mvnx.gz` (Xsens MVNX).
pub fn read_body(path: &Path) -> Result<crate::motion::Motion> {
    match BodyFormat::of(path) {
        Some(BodyFormat::NymeriaNpz) => nymeria::read_nymeria_motion(path),
        Some(BodyFormat::Bvh) => bvh::read_bvh_motion(path, &bvh::BvhOptions::default()),
        Some(BodyFormat::Mvnx) => mvnx::read_mvnx_motion(path),
        None => Err(Error::data(
            path,
            crate::error::Location::Whole,
            crate::error::ErrorKind::Syntax,
            "unknown body format: expected .npz (Nymeria), .bvh, .bvh.gz, .mvnx or .mvnx.gz",
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn body_format_by_name() {
        let of = |s: &str| BodyFormat::of(Path::new(s));
        assert_eq!(of("seq/body/xdata.npz"), Some(BodyFormat::NymeriaNpz));
        assert_eq!(of("clip.BVH"), Some(BodyFormat::Bvh));
        assert_eq!(of("clip.bvh.gz"), Some(BodyFormat::Bvh));
        assert_eq!(of("take.mvnx"), Some(BodyFormat::Mvnx));
        assert_eq!(of("take.mvnx.gz"), Some(BodyFormat::Mvnx));
        assert_eq!(of("points.csv.gz"), None);
        assert_eq!(of("x.npz.gz"), None);
        let e = read_body(Path::new("motion.fbx")).unwrap_err();
        assert_eq!(e.kind(), Some(crate::error::ErrorKind::Syntax));
        assert!(e.to_string().contains("motion.fbx"));
    }

    #[test]
    fn read_body_reads_bvh_gz() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../../shared/data/bandai-namco/dataset-1/data/dataset-1_bow_active_001.bvh.gz");
        if !p.is_file() {
            return;
        }
        let m = read_body(&p).unwrap();
        assert_eq!((m.joints(), m.frames(), m.fps), (22, 128, 30.0));
    }

    /// A FIFO or a folder named as an input is refused at once (opening a FIFO would block forever).
    #[cfg(unix)]
    #[test]
    fn refuses_fifos_and_folders_up_front() {
        let d = tempfile::tempdir().unwrap();
        let fifo = d.path().join("closed_loop_trajectory.csv");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status().map(|s| s.success()).unwrap_or(false);
        if made {
            let e = crate::io::aria::read_trajectory(&fifo).unwrap_err();
            assert!(e.to_string().contains("closed_loop_trajectory.csv") && e.to_string().contains("FIFO"), "{e}");
        } else {
            eprintln!("mkfifo unavailable; FIFO case not exercised");
        }
        let e = read_body(&d.path().join("x.bvh").join("..").join("x.bvh")).unwrap_err();
        assert!(matches!(e, Error::Io { .. }), "{e}");
        std::fs::create_dir(d.path().join("dir.bvh")).unwrap();
        let e = read_body(&d.path().join("dir.bvh")).unwrap_err();
        assert!(e.to_string().contains("a folder"), "{e}");
    }
}
