//! Small `.npy` helpers (golden files, image embeddings, exports).

use std::path::Path;

use crate::error::{InferError, Result};

/// Reads a float `.npy` (f32 or f64) as f32 values with its shape.
pub fn read_npy_f32(path: &Path) -> Result<(Vec<u64>, Vec<f32>)> {
    let bytes = std::fs::read(path).map_err(InferError::io(path))?;
    let npy =
        npyz::NpyFile::new(&bytes[..]).map_err(|e| InferError::invalid_file(path, format!("not an .npy file: {e}")))?;
    let shape = npy.shape().to_vec();
    let dtype = npy.dtype();
    let bad = |e: std::io::Error| InferError::invalid_file(path, e.to_string());
    let data = match dtype {
        npyz::DType::Plain(t) if t.type_char() == npyz::TypeChar::Float && t.size_field() == 4 => {
            npy.into_vec::<f32>().map_err(bad)?
        }
        npyz::DType::Plain(t) if t.type_char() == npyz::TypeChar::Float && t.size_field() == 8 => {
            npy.into_vec::<f64>().map_err(bad)?.into_iter().map(|v| v as f32).collect()
        }
        other => {
            return Err(InferError::invalid_file(path, format!("dtype {:?} is not float32/float64", other.descr())))
        }
    };
    Ok((shape, data))
}
