//! Loading ONNX Runtime, and building sessions.
//!
//! hmd2 uses `ort` with `load-dynamic`: nothing is downloaded at build time, and the runtime
//! library (ONNX Runtime 1.x, e.g. the one in the PyPI `onnxruntime` wheel's
//! `onnxruntime/capi/` folder) is opened when the first session is made, from:
//!
//! 1. the file given to [`set_library_path`] (call it before the first session);
//! 2. otherwise `ORT_DYLIB_PATH`, when set and non-empty (it must name an existing file);
//! 3. otherwise [`InferError::RuntimeNotFound`], which says how to configure it.
//!
//! The library never searches the file system on its own: where the runtime lives is the
//! application's choice. hmd2's binaries look for the checkout's `.venv` and use
//! [`find_in_venv`] to pick the library inside it.
//!
//! The library is loaded once per process; later sessions reuse it
//! ([`loaded_library`] says from where).
//!
//! Sessions default to **one intra-op thread** (docs/design.md §7: two threads were slower on the
//! 2-core machines), with all graph optimisations. The `cuda` feature adds the CUDA execution
//! provider ([`Execution::Cuda`]), which needs the GPU build of the runtime library.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock, PoisonError};

use ort::session::builder::GraphOptimizationLevel;
use ort::session::Session;

use crate::error::{InferError, Result};

/// Environment variable naming the runtime library file.
pub const ORT_DYLIB_ENV: &str = "ORT_DYLIB_PATH";

/// How the runtime library was configured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RuntimeSource {
    /// [`set_library_path`].
    Explicit,
    /// The `ORT_DYLIB_PATH` environment variable.
    Environment,
}

/// The runtime library file and how it was configured.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RuntimeLocation {
    /// The shared library file.
    pub path: PathBuf,
    /// Where the path came from.
    pub source: RuntimeSource,
}

/// The path given to [`set_library_path`]. A plain `Option<PathBuf>` cannot be left half-written
/// by a panicking thread, so a poisoned lock is taken over as it is.
static CONFIGURED: Mutex<Option<PathBuf>> = Mutex::new(None);

/// Sets the runtime library file to load (`libonnxruntime.so.1.x`, `libonnxruntime.1.x.dylib`
/// or `onnxruntime.dll`); it takes precedence over `ORT_DYLIB_PATH`. Call it before the first
/// session: once the runtime is loaded, setting the same file again is accepted and another
/// file is refused ([`InferError::RuntimeAlreadyLoaded`]).
pub fn set_library_path(path: impl Into<PathBuf>) -> Result<()> {
    let path = path.into();
    if !path.is_file() {
        return Err(InferError::RuntimeNotFound(format!(
            "{} (given to set_library_path) is not a file; point it at the runtime library, e.g. \
             .venv/lib/python3.11/site-packages/onnxruntime/capi/libonnxruntime.so.1.32.0",
            path.display()
        )));
    }
    if let Some(loaded) = loaded_library() {
        return if same_file(&loaded.path, &path) {
            Ok(())
        } else {
            Err(InferError::RuntimeAlreadyLoaded { loaded: loaded.path, requested: path })
        };
    }
    *CONFIGURED.lock().unwrap_or_else(PoisonError::into_inner) = Some(path);
    Ok(())
}

fn same_file(a: &Path, b: &Path) -> bool {
    a == b || matches!((a.canonicalize(), b.canonicalize()), (Ok(x), Ok(y)) if x == y)
}

/// The library file that the first session will load (see the module docs for the order).
pub fn library_location() -> Result<RuntimeLocation> {
    if let Some(path) = CONFIGURED.lock().unwrap_or_else(PoisonError::into_inner).clone() {
        return Ok(RuntimeLocation { path, source: RuntimeSource::Explicit });
    }
    match std::env::var_os(ORT_DYLIB_ENV).filter(|v| !v.is_empty()) {
        Some(v) => {
            let path = PathBuf::from(v);
            if !path.is_file() {
                return Err(InferError::RuntimeNotFound(format!(
                    "{ORT_DYLIB_ENV}={} does not name a file; point it at libonnxruntime.so.1.x (e.g. \
                     .venv/lib/python3.11/site-packages/onnxruntime/capi/libonnxruntime.so.1.32.0) or unset it",
                    path.display()
                )));
            }
            Ok(RuntimeLocation { path, source: RuntimeSource::Environment })
        }
        None => Err(InferError::RuntimeNotFound(format!(
            "no runtime library configured: set {ORT_DYLIB_ENV} to the library file (the onnxruntime wheel's \
             onnxruntime/capi/libonnxruntime.so.1.x; `make venv` installs it in .venv) or call \
             hmd2_infer::runtime::set_library_path before the first session"
        ))),
    }
}

/// The runtime library inside one Python virtual environment, if there is one: the first
/// `lib/python3*/site-packages/onnxruntime/capi/` (newest Python first) holding
/// `libonnxruntime.so.<version>` (Linux; `libonnxruntime.<version>.dylib` on macOS,
/// `onnxruntime.dll` on Windows); the highest version wins when several are there (the wheel
/// ships no unversioned symlink). For applications that keep the runtime in a venv; pass the
/// result to [`set_library_path`].
pub fn find_in_venv(venv: &Path) -> Option<PathBuf> {
    let lib = venv.join("lib");
    let mut pythons: Vec<PathBuf> = std::fs::read_dir(&lib)
        .ok()?
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with("python3"))
        .map(|e| e.path())
        .collect();
    pythons.sort();
    for py in pythons.iter().rev() {
        let capi = py.join("site-packages").join("onnxruntime").join("capi");
        let Ok(rd) = std::fs::read_dir(&capi) else { continue };
        let mut found: Vec<(Vec<u32>, PathBuf)> = rd
            .filter_map(|e| e.ok())
            .filter_map(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                library_version(&name).map(|v| (v, e.path()))
            })
            .collect();
        found.sort();
        if let Some((_, p)) = found.pop() {
            return Some(p);
        }
    }
    None
}

/// The version of a runtime library file name (`libonnxruntime.so.1.32.0` → `[1, 32, 0]`), `None`
/// for other files (the providers' shared objects, Python modules).
fn library_version(name: &str) -> Option<Vec<u32>> {
    let v = if let Some(v) = name.strip_prefix("libonnxruntime.so.") {
        v
    } else if let Some(v) = name.strip_prefix("libonnxruntime.").and_then(|r| r.strip_suffix(".dylib")) {
        v
    } else if name == "onnxruntime.dll" || name == "libonnxruntime.so" || name == "libonnxruntime.dylib" {
        ""
    } else {
        return None;
    };
    if v.is_empty() {
        return Some(Vec::new());
    }
    v.split('.').map(|p| p.parse().ok()).collect()
}

struct Loaded {
    env: ort::environment::Environment,
    location: RuntimeLocation,
}

static RUNTIME: OnceLock<std::result::Result<Loaded, (PathBuf, String)>> = OnceLock::new();

/// Where the runtime was loaded from; `None` before the first session (or when loading failed).
pub fn loaded_library() -> Option<RuntimeLocation> {
    match RUNTIME.get() {
        Some(Ok(l)) => Some(l.location.clone()),
        _ => None,
    }
}

/// Loads the runtime library (once per process) and returns the shared environment.
pub(crate) fn environment() -> Result<ort::environment::Environment> {
    if let Some(r) = RUNTIME.get() {
        return as_result(r);
    }
    // Not found is not cached: the application may still configure the path and retry.
    let location = library_location()?;
    let r = RUNTIME.get_or_init(|| {
        let built = ort::init_from(&location.path)
            .map_err(|e| e.to_string())
            .and_then(|b| b.with_name("hmd2").with_telemetry(false).build().map_err(|e| e.to_string()));
        match built {
            Ok(env) => Ok(Loaded { env, location: location.clone() }),
            Err(e) => Err((location.path.clone(), e)),
        }
    });
    as_result(r)
}

fn as_result(r: &std::result::Result<Loaded, (PathBuf, String)>) -> Result<ort::environment::Environment> {
    match r {
        Ok(l) => Ok(l.env.clone()),
        Err((path, detail)) => {
            Err(InferError::RuntimeLoad { path: path.clone(), detail: detail.clone(), min_minor: ort::MINOR_VERSION })
        }
    }
}

/// Where a session runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Execution {
    /// ONNX Runtime's CPU execution provider.
    #[default]
    Cpu,
    /// The CUDA execution provider on a device (needs the `cuda` feature and the GPU runtime
    /// library, `onnxruntime-gpu`); ONNX Runtime falls back to the CPU for unsupported nodes.
    Cuda {
        /// The CUDA device ordinal.
        device_id: i32,
    },
}

/// How sessions are built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SessionConfig {
    /// Intra-op threads per session (default 1, docs/design.md §7).
    pub intra_threads: usize,
    /// The execution provider.
    pub execution: Execution,
}

impl Default for SessionConfig {
    fn default() -> Self {
        Self { intra_threads: 1, execution: Execution::Cpu }
    }
}

/// Opens one ONNX graph as a session (loading the runtime library first if needed).
pub fn open_session(path: &Path, config: &SessionConfig) -> Result<Session> {
    let env = environment()?;
    let what = || format!("opening {}", path.display());
    let mut builder = Session::builder(&env)
        .map_err(InferError::ort(what()))?
        .with_optimization_level(GraphOptimizationLevel::All)
        .map_err(|e| InferError::ort(what())(e.into()))?
        .with_intra_threads(config.intra_threads.max(1))
        .map_err(|e| InferError::ort(what())(e.into()))?
        .with_inter_threads(1)
        .map_err(|e| InferError::ort(what())(e.into()))?;
    match config.execution {
        Execution::Cpu => {}
        #[cfg(feature = "cuda")]
        Execution::Cuda { device_id } => {
            builder = builder
                .with_execution_providers([ort::ep::CUDA::default().with_device_id(device_id).build()])
                .map_err(|e| InferError::ort(what())(e.into()))?;
        }
        #[cfg(not(feature = "cuda"))]
        Execution::Cuda { .. } => {
            return Err(InferError::invalid(
                "SessionConfig::execution",
                "CUDA execution was requested but hmd2-infer was built without the `cuda` feature",
            ))
        }
    }
    builder.commit_from_file(path).map_err(InferError::ort(what()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn library_names() {
        assert_eq!(library_version("libonnxruntime.so.1.32.0"), Some(vec![1, 32, 0]));
        assert_eq!(library_version("libonnxruntime.1.20.1.dylib"), Some(vec![1, 20, 1]));
        assert_eq!(library_version("libonnxruntime_providers_shared.so"), None);
        assert_eq!(library_version("onnxruntime_pybind11_state.so"), None);
    }
}
