//! Finding and loading ONNX Runtime, and building sessions.
//!
//! hmd2 uses `ort` with `load-dynamic`: nothing is downloaded at build time, and the runtime
//! library is opened when the first session is made. The library comes from the PyPI
//! `onnxruntime` wheel (`make venv` installs it). [`find_onnxruntime`] looks, in order:
//!
//! 1. `ORT_DYLIB_PATH`, when set and non-empty (it must name an existing file);
//! 2. walking up from the current directory, then from the executable's directory, the first
//!    `.venv/lib/python3*/site-packages/onnxruntime/capi/` holding `libonnxruntime.so.<version>`
//!    (Linux; `libonnxruntime.<version>.dylib` on macOS, `onnxruntime.dll` on Windows); the
//!    highest version wins when several are there (the wheel ships no unversioned symlink);
//! 3. otherwise [`InferError::RuntimeNotFound`], which tells the user to run `make venv` or set
//!    `ORT_DYLIB_PATH`.
//!
//! The library is loaded once per process ([`environment`]); later calls reuse it.
//!
//! Sessions default to **one intra-op thread** (DESIGN.md §7: two threads were slower on the
//! 2-core machines), with all graph optimisations. The `cuda` feature adds the CUDA execution
//! provider ([`Execution::Cuda`]), which needs the GPU build of the runtime library.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::session::builder::GraphOptimizationLevel;
use ort::session::Session;

use crate::error::{InferError, Result};

/// Environment variable that overrides the library lookup.
pub const ORT_DYLIB_ENV: &str = "ORT_DYLIB_PATH";

/// Where the runtime library was found and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RuntimeLocation {
    pub path: PathBuf,
    /// `"ORT_DYLIB_PATH"` or the `.venv` folder it was found in.
    pub source: String,
}

/// Finds the ONNX Runtime shared library (see the module docs for the order).
pub fn find_onnxruntime() -> Result<RuntimeLocation> {
    if let Some(v) = std::env::var_os(ORT_DYLIB_ENV).filter(|v| !v.is_empty()) {
        let p = PathBuf::from(v);
        if !p.is_file() {
            return Err(InferError::RuntimeNotFound(format!(
                "{ORT_DYLIB_ENV}={} does not name a file; point it at libonnxruntime.so.1.x (e.g. \
                 .venv/lib/python3.11/site-packages/onnxruntime/capi/libonnxruntime.so.1.32.0) or unset it",
                p.display()
            )));
        }
        return Ok(RuntimeLocation { path: p, source: ORT_DYLIB_ENV.to_string() });
    }
    let mut starts = Vec::new();
    if let Ok(cwd) = std::env::current_dir() {
        starts.push(cwd);
    }
    if let Some(dir) = std::env::current_exe().ok().and_then(|e| e.parent().map(Path::to_path_buf)) {
        starts.push(dir);
    }
    for start in &starts {
        for dir in start.ancestors() {
            let venv = dir.join(".venv");
            if let Some(path) = find_in_venv(&venv) {
                return Ok(RuntimeLocation { path, source: venv.display().to_string() });
            }
        }
    }
    Err(InferError::RuntimeNotFound(format!(
        "no .venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so.* above {}; run `make venv` in the \
         hmd2 checkout (it installs the onnxruntime wheel), or set {ORT_DYLIB_ENV} to the library file",
        starts.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(" or ")
    )))
}

/// The runtime library inside one virtual environment, if there is one.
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

/// Loads the runtime library (once per process) and returns the shared environment and where
/// the library came from.
pub fn environment() -> Result<(ort::environment::Environment, RuntimeLocation)> {
    if let Some(r) = RUNTIME.get() {
        return as_result(r);
    }
    let location = find_onnxruntime()?;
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

fn as_result(
    r: &std::result::Result<Loaded, (PathBuf, String)>,
) -> Result<(ort::environment::Environment, RuntimeLocation)> {
    match r {
        Ok(l) => Ok((l.env.clone(), l.location.clone())),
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
    Cuda { device_id: i32 },
}

/// How sessions are built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SessionConfig {
    /// Intra-op threads per session (default 1, DESIGN.md §7).
    pub intra_threads: usize,
    pub execution: Execution,
}

impl Default for SessionConfig {
    fn default() -> Self {
        Self { intra_threads: 1, execution: Execution::Cpu }
    }
}

/// Opens one ONNX graph as a session.
pub fn open_session(path: &Path, config: &SessionConfig) -> Result<Session> {
    let (env, _) = environment()?;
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
            return Err(InferError::InvalidInput(
                "CUDA execution was requested but hmd2-infer was built without the `cuda` feature".into(),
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

    #[test]
    fn finds_the_highest_version_in_a_venv() {
        let d = tempfile::tempdir().unwrap();
        let capi = d.path().join(".venv/lib/python3.11/site-packages/onnxruntime/capi");
        std::fs::create_dir_all(&capi).unwrap();
        for n in ["libonnxruntime.so.1.9.0", "libonnxruntime.so.1.32.0", "libonnxruntime_providers_shared.so"] {
            std::fs::write(capi.join(n), b"").unwrap();
        }
        let p = find_in_venv(&d.path().join(".venv")).unwrap();
        assert!(p.ends_with("libonnxruntime.so.1.32.0"), "{}", p.display());
        assert!(find_in_venv(&d.path().join("nothing")).is_none());
    }
}
