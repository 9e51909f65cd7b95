//! hmd2-viewer (not built yet).
