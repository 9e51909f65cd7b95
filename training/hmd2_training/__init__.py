"""hmd2 training package: trains and exports the models the Rust engine runs.

Definitions (features, canonicalisation, voxel grids) live once, in Rust (hmd2-core); this
package reads the tensors the engine exports and proves, through the golden files in
``tests/golden/``, that its geometry helpers compute the same numbers.
"""
