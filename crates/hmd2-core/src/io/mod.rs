//! Readers and writers of the real data formats (DESIGN.md §3). Each converts to hmd2's
//! conventions (metres, Z up, glam quaternions) once, at the boundary, and reports bad input as
//! a typed [`crate::Error`] naming the file, the place and the problem.

pub mod aria;
pub mod bvh;

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use crate::error::{Error, Result};

/// Opens a file for reading, transparently gunzipping `*.gz`.
pub fn open_maybe_gz(path: &Path) -> Result<Box<dyn Read>> {
    let f = File::open(path).map_err(|e| Error::io(path, e))?;
    let r = BufReader::with_capacity(1 << 16, f);
    if path.extension().is_some_and(|e| e == "gz") {
        Ok(Box::new(flate2::read::MultiGzDecoder::new(r)))
    } else {
        Ok(Box::new(r))
    }
}

/// Reads a ground-truth body file by extension: `.npz` (Nymeria xdata), `.bvh`, `.mvnx`.
pub fn read_body(path: &Path) -> Result<crate::motion::Motion> {
    Err(Error::data(
        path,
        crate::error::Location::Whole,
        crate::error::ErrorKind::Missing,
        "body readers are not built yet",
    ))
}
