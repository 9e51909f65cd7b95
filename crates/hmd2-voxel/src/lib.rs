//! hmd2-voxel (not built yet).
