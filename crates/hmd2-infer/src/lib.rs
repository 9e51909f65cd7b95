//! hmd2-infer (not built yet).
