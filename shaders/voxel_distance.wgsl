// Environment feature of hmd2 (docs/design.md §6): for every (frame, voxel), the distance from the
// voxel centre to the closest scene point inside the frame's yaw-aligned 2 m cube, truncated at
// 0.1 m. Host code: crates/hmd2-voxel/src/gpu.rs, which also documents the buffers.
//
// Arithmetic: the same f32 recipe as the CPU paths (crates/hmd2-voxel/src/cube.rs) with explicit
// fma, so a compiler has no multiply-add left to contract differently.
//
// Loop budget (lavapipe stops an invocation after 65,535 loop iterations in total, silently):
// an invocation visits ≤ 4 × 4 columns; per column ≤ max_probe (≤ 256) hash probes and two
// binary searches (≤ 33 steps each); it scans at most `chunk_size` (≤ 32,768) points in total —
// its share [gid.z · chunk_size, (gid.z + 1) · chunk_size) of the voxel's candidates. Larger
// candidate sets are covered by more chunks (dispatch z) whose minima meet in atomicMin.
// Worst case: 16 + 16 · (256 + 66) + 32,768 = 37,936 < 65,535.

struct Params {
    // VOXEL_OFFSETS_M[0..10] in .x .y .z .w order (the last two unused).
    offsets: array<vec4<f32>, 3>,
    n_values: u32,    // frames in this dispatch × 1000
    table_mask: u32,  // hash table slots − 1 (a power of two − 1)
    max_probe: u32,   // longest probe sequence of any stored column
    chunk_size: u32,  // points one invocation may scan
    row_pitch: u32,   // invocations per row of workgroups: flat = gid.x + gid.y · row_pitch
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
};

struct Frame {
    centre: vec4<f32>,   // .xyz: cube centre in the scene frame (m)
    heading: vec4<f32>,  // .xy: (cos yaw, sin yaw)
};

@group(0) @binding(0) var<uniform> params: Params;
// Scene-frame points (.xyz, m), sorted by column (ix, iy) and by z inside a column.
@group(0) @binding(1) var<storage, read> points: array<vec4<f32>>;
// Hash slots (ix bits, iy bits, start, count); count == 0 marks an empty slot.
@group(0) @binding(2) var<storage, read> table: array<vec4<u32>>;
@group(0) @binding(3) var<storage, read> frames: array<Frame>;
// f32 bits of the values, [frame][i][j][k]; non-negative floats order like their bits.
@group(0) @binding(4) var<storage, read_write> out_bits: array<atomic<u32>>;

const TRUNCATION: f32 = 0.1;
const HALF_EXTENT: f32 = 1.0;
const INV_CELL: f32 = 10.0;
// The 0.1 m ball plus 2 mm of slack so f32 rounding never drops a cell.
const REACH: f32 = 0.102;
const VOXELS: u32 = 1000u;
const FAR: f32 = 1e30;

fn column_hash(ix: i32, iy: i32) -> u32 {
    var h = (bitcast<u32>(ix) * 0x8da6b343u) ^ (bitcast<u32>(iy) * 0xd8163841u);
    h ^= h >> 16u;
    h *= 0x7feb352du;
    h ^= h >> 15u;
    h *= 0x846ca68bu;
    h ^= h >> 16u;
    return h;
}

// (start, count) of column (ix, iy); count 0 when the column is empty.
fn find_column(ix: i32, iy: i32) -> vec2<u32> {
    let kx = bitcast<u32>(ix);
    let ky = bitcast<u32>(iy);
    var slot = column_hash(ix, iy) & params.table_mask;
    for (var t = 0u; t < params.max_probe; t++) {
        let s = table[slot];
        if (s.w == 0u) {
            break;
        }
        if (s.x == kx && s.y == ky) {
            return s.zw;
        }
        slot = (slot + 1u) & params.table_mask;
    }
    return vec2<u32>(0u, 0u);
}

// First index in [lo, hi) of a z-sorted run whose z is ≥ z (or > z when `after`).
fn search_z(lo_in: u32, hi_in: u32, z: f32, after: bool) -> u32 {
    var lo = lo_in;
    var hi = hi_in;
    for (var step = 0u; step < 33u && lo < hi; step++) {
        let mid = lo + (hi - lo) / 2u;
        let pz = points[mid].z;
        let before = select(pz < z, pz <= z, after);
        if (before) {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return lo;
}

fn voxel_offset(n: u32) -> f32 {
    return params.offsets[n / 4u][n % 4u];
}

fn cell_of(x: f32) -> i32 {
    return i32(floor(x * INV_CELL));
}

@compute @workgroup_size(64)
fn fill(@builtin(global_invocation_id) gid: vec3<u32>) {
    let flat = gid.x + gid.y * params.row_pitch;
    if (flat < params.n_values) {
        atomicStore(&out_bits[flat], bitcast<u32>(TRUNCATION));
    }
}

@compute @workgroup_size(64)
fn voxel_distance(@builtin(global_invocation_id) gid: vec3<u32>) {
    let flat = gid.x + gid.y * params.row_pitch;
    if (flat >= params.n_values) {
        return;
    }
    let f = flat / VOXELS;
    let v = flat % VOXELS;
    let i = v / 100u;
    let j = (v / 10u) % 10u;
    let k = v % 10u;

    let frame = frames[f];
    let cen = frame.centre.xyz;
    let cs = frame.heading.x;
    let sn = frame.heading.y;
    let ox = voxel_offset(i);
    let oy = voxel_offset(j);
    let oz = voxel_offset(k);

    // The voxel centre in the scene frame, only to choose the cells its ball reaches.
    let vx = cen.x + (cs * ox - sn * oy);
    let vy = cen.y + (sn * ox + cs * oy);
    let vz = cen.z + oz;
    let x0 = cell_of(vx - REACH);
    let y0 = cell_of(vy - REACH);
    let nx = clamp(cell_of(vx + REACH) - x0 + 1, 0, 4);
    let ny = clamp(cell_of(vy + REACH) - y0 + 1, 0, 4);
    let zlo = vz - REACH;
    let zhi = vz + REACH;

    let chunk_lo = gid.z * params.chunk_size;
    let chunk_hi = chunk_lo + params.chunk_size;
    var seen = 0u;  // candidates in the columns before this one
    var best = FAR;
    for (var a = 0; a < nx; a++) {
        for (var b = 0; b < ny; b++) {
            let col = find_column(x0 + a, y0 + b);
            if (col.y == 0u) {
                continue;
            }
            let lo = search_z(col.x, col.x + col.y, zlo, false);
            let hi = search_z(lo, col.x + col.y, zhi, true);
            let n = hi - lo;
            // This chunk's share of candidates [seen, seen + n).
            let s0 = max(seen, chunk_lo);
            let s1 = min(seen + n, chunk_hi);
            for (var m = s0; m < s1; m++) {
                let p = points[lo + (m - seen)].xyz;
                let d = p - cen;
                let u = fma(cs, d.x, sn * d.y);
                let w = fma(cs, d.y, -(sn * d.x));
                if (abs(u) <= HALF_EXTENT && abs(w) <= HALF_EXTENT && abs(d.z) <= HALF_EXTENT) {
                    let ex = u - ox;
                    let ey = w - oy;
                    let ez = d.z - oz;
                    best = min(best, fma(ex, ex, fma(ey, ey, ez * ez)));
                }
            }
            seen += n;
        }
    }
    let value = min(sqrt(best), TRUNCATION);
    if (value < TRUNCATION) {
        atomicMin(&out_bits[flat], bitcast<u32>(value));
    }
}
