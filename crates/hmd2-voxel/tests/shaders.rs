//! Every WGSL file of the workspace parses and validates with naga (no GPU needed).

use std::path::Path;

#[test]
fn every_wgsl_file_validates() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shaders");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "wgsl"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no .wgsl files in {}", dir.display());
    for path in &files {
        let src = std::fs::read_to_string(path).unwrap();
        let module = naga::front::wgsl::parse_str(&src)
            .unwrap_or_else(|e| panic!("{}:\n{}", path.display(), e.emit_to_string(&src)));
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
            .validate(&module)
            .unwrap_or_else(|e| panic!("{}:\n{}", path.display(), e.emit_to_string(&src)));
    }
}

#[cfg(feature = "gpu")]
#[test]
fn the_voxel_kernel_is_the_file_on_disk() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shaders/voxel_distance.wgsl");
    assert_eq!(std::fs::read_to_string(path).unwrap(), hmd2_voxel::gpu::SHADER_SOURCE);
}
