// hmd2-viewer's 3D scene: points (screen-size squares coloured by height, filtered by confidence
// on the GPU so that a slider never re-uploads millions of points), lines (bones, trajectory,
// grids) and discs (joints and voxels, shaded like spheres). World frame: metres, Z up.
// Output colours are sRGB-encoded values written to an Rgba8Unorm target (egui's convention).

struct Camera {
    // proj · view, computed once on the CPU (the points pass runs its vertex shader millions of times)
    view_proj: mat4x4<f32>,
    view: mat4x4<f32>,
    proj: mat4x4<f32>,
    // width px, height px, 1/width, 1/height
    viewport: vec4<f32>,
    // point size px, z of the colour map's 0, z of its 1, unused
    points: vec4<f32>,
    // max inv_dist_std, max dist_std (a point is drawn when both are strictly below), unused ×2
    confidence: vec4<f32>,
};

@group(0) @binding(0) var<uniform> cam: Camera;

// Corner i of a square drawn as a 4-vertex triangle strip: (−1,−1), (1,−1), (−1,1), (1,1).
fn quad_corner(i: u32) -> vec2<f32> {
    return vec2<f32>(f32(i & 1u) * 2.0 - 1.0, f32((i >> 1u) & 1u) * 2.0 - 1.0);
}

// Google's Turbo colour map, polynomial fit (Mikhailov 2019), x in [0, 1].
fn turbo(x: f32) -> vec3<f32> {
    let r4 = vec4<f32>(0.13572138, 4.61539260, -42.66032258, 132.13108234);
    let g4 = vec4<f32>(0.09140261, 2.19418839, 4.84296658, -14.18503333);
    let b4 = vec4<f32>(0.10667330, 12.64194608, -60.58204836, 110.36276771);
    let r2 = vec2<f32>(-152.94239396, 59.28637943);
    let g2 = vec2<f32>(4.27729857, 2.82956604);
    let b2 = vec2<f32>(-89.90310912, 27.34824973);
    let v4 = vec4<f32>(1.0, x, x * x, x * x * x);
    let v2 = v4.zw * v4.z;
    return clamp(vec3<f32>(
        dot(v4, r4) + dot(v2, r2),
        dot(v4, g4) + dot(v2, g2),
        dot(v4, b4) + dot(v2, b2),
    ), vec3<f32>(0.0), vec3<f32>(1.0));
}

struct PointOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec3<f32>,
};

@vertex
fn vs_points(
    @builtin(vertex_index) vi: u32,
    @location(0) position: vec3<f32>,
    @location(1) confidence: vec2<f32>,
) -> PointOut {
    var out: PointOut;
    let keep = confidence.x < cam.confidence.x && confidence.y < cam.confidence.y;
    let clip = cam.view_proj * vec4<f32>(position, 1.0);
    let c = quad_corner(vi);
    // Half a point size in NDC is size/width; times w to undo the perspective divide.
    let offset = c * cam.points.x * cam.viewport.zw * clip.w;
    out.clip = select(vec4<f32>(2.0, 2.0, 2.0, 1.0), clip + vec4<f32>(offset, 0.0, 0.0), keep);
    let h = clamp((position.z - cam.points.y) / max(cam.points.z - cam.points.y, 1e-3), 0.0, 1.0);
    out.color = turbo(0.1 + 0.8 * h);
    return out;
}

@fragment
fn fs_points(in: PointOut) -> @location(0) vec4<f32> {
    return vec4<f32>(in.color, 1.0);
}

struct LineOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
};

@vertex
fn vs_lines(@location(0) position: vec3<f32>, @location(1) color: vec4<f32>) -> LineOut {
    var out: LineOut;
    out.clip = cam.view_proj * vec4<f32>(position, 1.0);
    out.color = color;
    return out;
}

@fragment
fn fs_lines(in: LineOut) -> @location(0) vec4<f32> {
    return in.color;
}

struct DiscOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
    @location(1) corner: vec2<f32>,
};

@vertex
fn vs_discs(
    @builtin(vertex_index) vi: u32,
    @location(0) center_radius: vec4<f32>,
    @location(1) color: vec4<f32>,
) -> DiscOut {
    var out: DiscOut;
    let c = quad_corner(vi);
    // A camera-facing square of the sphere's radius, in view space.
    let view_pos = cam.view * vec4<f32>(center_radius.xyz, 1.0);
    out.clip = cam.proj * (view_pos + vec4<f32>(c * center_radius.w, 0.0, 0.0));
    out.color = color;
    out.corner = c;
    return out;
}

@fragment
fn fs_discs(in: DiscOut) -> @location(0) vec4<f32> {
    let r2 = dot(in.corner, in.corner);
    if (r2 > 1.0) {
        discard;
    }
    let n = vec3<f32>(in.corner.x, in.corner.y, sqrt(1.0 - r2));
    let light = 0.35 + 0.65 * max(dot(n, normalize(vec3<f32>(-0.4, 0.6, 0.7))), 0.0);
    return vec4<f32>(in.color.rgb * light, in.color.a);
}
