//! Shared by the file-based targets: the readers of zip/XML/gzip formats take a path, so each
//! input is written to a per-process scratch file (on /dev/shm when there is one) and read back.
#![allow(dead_code)]

use std::path::PathBuf;

/// A scratch folder of this process, created once.
pub fn scratch_dir() -> PathBuf {
    let base = if std::path::Path::new("/dev/shm").is_dir() { PathBuf::from("/dev/shm") } else { std::env::temp_dir() };
    let d = base.join(format!("hmd2-fuzz-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&d);
    d
}

/// Writes `data` to `name` in this process's scratch folder and returns its path.
pub fn scratch_file(name: &str, data: &[u8]) -> PathBuf {
    let p = scratch_dir().join(name);
    std::fs::write(&p, data).expect("scratch file");
    p
}
