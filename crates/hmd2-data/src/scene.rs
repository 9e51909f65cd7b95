//! Synthetic semi-dense SLAM points around a real mocap clip.
//!
//! The scene model (all lengths in metres, in the clip's own frame with the floor at `floor_z`):
//! - **Room**: the axis-aligned box around the body's horizontal path, grown by U(1.5, 3.0) m on
//!   each side; walls of height U(2.4, 3.0) m.
//! - **Floor**: semi-dense SLAM only finds points where there is texture, so the floor is a few
//!   textured patches (rugs, tiles, clutter: 3–8 rectangles of 0.3–1.5 m at 400–1500 points/m²)
//!   over a sparser background (50–150 points/m²). All at the true floor height.
//! - **Walls**: 60–150 points/m² background with textured patches (posters, frames, doors; 400–1000).
//! - **Furniture**: 1–4 boxes (a low table 0.4–0.5 m, a table 0.7–0.8 m or a shelf 1.5–2.0 m high)
//!   placed at least 0.6 m from every point of the body's path, with points on their top
//!   surface (400–1000 points/m²) and on their vertical edges (200 points/m).
//! - **Measurement** (fitted to the real MPS sample, whose `inv_dist_std` has median 0.0031 and
//!   5–95 % range 0.0003–0.027, and `dist_std = inv_dist_std · d²` with `d` the depth from the
//!   observing camera): each point is seen from a random head position of the clip at depth `d`
//!   (≥ 0.5 m); `log10(inv_dist_std) ~ N(log10 0.003, 0.55)`, `dist_std = inv_dist_std · d²`, and
//!   the point is displaced along the viewing ray by Gaussian noise of σ = `dist_std`. 6 %
//!   outliers spread through the room volume with 10× the `inv_dist_std`. About a fifth of the
//!   points pass the default confidence filter (the real sample: 22 %).

use hmd2_core::glam::{Vec2, Vec3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// The points of a synthetic scene with their uncertainties.
#[derive(Debug, Default, Clone)]
pub struct SyntheticPoints {
    /// Point positions (m, the clip frame).
    pub positions: Vec<Vec3>,
    /// MPS `inv_dist_std` of each point (1/m).
    pub inv_dist_std: Vec<f32>,
    /// MPS `dist_std` of each point (m).
    pub dist_std: Vec<f32>,
}

/// What the generator drew, for the sequence's JSON.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SceneDescription {
    /// Floor height (m, the clip frame).
    pub floor_z: f32,
    /// The room's horizontal lower corner (m).
    pub room_min: [f32; 2],
    /// The room's horizontal upper corner (m).
    pub room_max: [f32; 2],
    /// Wall height above the floor (m).
    pub wall_height: f32,
    /// The furniture boxes that were placed.
    pub furniture: Vec<Furniture>,
    /// Number of points, outliers included.
    pub points: usize,
    /// How many of them are on real props (SAMP); not written when 0.
    #[serde(skip_serializing_if = "is_zero")]
    pub prop_points: usize,
}

/// One furniture box of a scene.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Furniture {
    /// `low table`, `table` or `shelf`.
    pub kind: &'static str,
    /// Lower corner (m, the clip frame; z = the floor).
    pub min: [f32; 3],
    /// Upper corner (m; z = the top surface).
    pub max: [f32; 3],
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

struct Builder<'a> {
    rng: &'a mut ChaCha8Rng,
    heads: &'a [Vec3],
    out: SyntheticPoints,
}

impl Builder<'_> {
    fn push(&mut self, p: Vec3, outlier: bool) {
        // The point was triangulated from one of the wearer's head positions.
        let view = self.heads.get(self.rng.gen_range(0..self.heads.len().max(1))).copied().unwrap_or(p + Vec3::Z);
        let ray = p - view;
        let d = ray.length().max(0.5);
        let n: f32 = Normal::new(0.0f32, 1.0).map(|n| n.sample(self.rng)).unwrap_or(0.0);
        let inv_dist_std = 0.003 * 10f32.powf(0.55 * n) * if outlier { 10.0 } else { 1.0 };
        let dist_std = inv_dist_std * d * d;
        // Depth noise: along the viewing ray.
        let e: f32 = Normal::new(0.0f32, dist_std.min(1.0)).map(|n| n.sample(self.rng)).unwrap_or(0.0);
        let q = p + ray.normalize_or_zero() * e;
        self.out.positions.push(q);
        self.out.dist_std.push(dist_std);
        self.out.inv_dist_std.push(inv_dist_std);
    }

    /// `density` points per m² uniformly on the rectangle `origin + s·u + t·v`, s,t ∈ [0, 1].
    fn rect(&mut self, origin: Vec3, u: Vec3, v: Vec3, density: f32) {
        let area = u.cross(v).length();
        let n = poisson_count(self.rng, area * density);
        for _ in 0..n {
            let (s, t): (f32, f32) = (self.rng.gen(), self.rng.gen());
            self.push(origin + s * u + t * v, false);
        }
    }
}

fn poisson_count(rng: &mut ChaCha8Rng, mean: f32) -> usize {
    // Normal approximation is plenty for counts in the tens and more.
    let n = Normal::new(mean, mean.sqrt().max(1e-3)).map(|d| d.sample(rng)).unwrap_or(mean);
    n.max(0.0).round() as usize
}

/// Generates the points around a clip. `path_xy` is the body's horizontal path (e.g. root or
/// feet positions per frame), `heads` the head positions, both in the clip frame. `props` are
/// dense surface samples of real objects in the scene (SAMP's props, about 5,000 per m²): a
/// share U(10 %, 20 %) of them is kept (500–1,000 per m², like the furniture tops) and measured
/// like every other point. They are drawn last, so a build without props is unchanged.
pub fn synthesize(
    rng: &mut ChaCha8Rng,
    path_xy: &[Vec2],
    heads: &[Vec3],
    floor_z: f32,
    props: &[Vec3],
) -> (SyntheticPoints, SceneDescription) {
    let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
    for p in path_xy {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    if !lo.is_finite() {
        lo = Vec2::ZERO;
        hi = Vec2::ZERO;
    }
    let room_min = lo - Vec2::new(rng.gen_range(1.5..3.0), rng.gen_range(1.5..3.0));
    let room_max = hi + Vec2::new(rng.gen_range(1.5..3.0), rng.gen_range(1.5..3.0));
    let wall_height = rng.gen_range(2.4..3.0);
    let size = room_max - room_min;
    let mut b = Builder { rng, heads, out: SyntheticPoints::default() };
    let z0 = floor_z;
    let corner = Vec3::new(room_min.x, room_min.y, z0);

    // Floor: sparse background plus textured patches.
    let bg = b.rng.gen_range(50.0..150.0);
    b.rect(corner, Vec3::X * size.x, Vec3::Y * size.y, bg);
    for _ in 0..b.rng.gen_range(3..=8) {
        let (w, h) = (b.rng.gen_range(0.3..1.5), b.rng.gen_range(0.3..1.5));
        let o = Vec3::new(b.rng.gen_range(room_min.x..room_max.x - w), b.rng.gen_range(room_min.y..room_max.y - h), z0);
        let density = b.rng.gen_range(400.0..1500.0);
        b.rect(o, Vec3::X * w, Vec3::Y * h, density);
    }

    // Walls: background and patches.
    let up = Vec3::Z * wall_height;
    let walls = [
        (corner, Vec3::X * size.x),
        (corner, Vec3::Y * size.y),
        (Vec3::new(room_max.x, room_min.y, z0), Vec3::Y * size.y),
        (Vec3::new(room_min.x, room_max.y, z0), Vec3::X * size.x),
    ];
    for (o, along) in walls {
        let density = b.rng.gen_range(60.0..150.0);
        b.rect(o, along, up, density);
        for _ in 0..b.rng.gen_range(1..=3) {
            let len = along.length();
            let w = b.rng.gen_range(0.4..1.2f32).min(len);
            let h = b.rng.gen_range(0.4..1.2f32);
            let s = b.rng.gen_range(0.0..(len - w).max(1e-3)) / len.max(1e-3);
            let z = b.rng.gen_range(0.3..(wall_height - h).max(0.31));
            let density = b.rng.gen_range(400.0..1000.0);
            b.rect(o + along * s + Vec3::Z * z, along.normalize() * w, Vec3::Z * h, density);
        }
    }

    // Furniture away from the path.
    let mut furniture = Vec::new();
    for _ in 0..b.rng.gen_range(1..=4) {
        let (kind, height) = match b.rng.gen_range(0..3) {
            0 => ("low table", b.rng.gen_range(0.4..0.5)),
            1 => ("table", b.rng.gen_range(0.7..0.8)),
            _ => ("shelf", b.rng.gen_range(1.5..2.0)),
        };
        let (w, d) = (b.rng.gen_range(0.4..1.4f32), b.rng.gen_range(0.4..0.9f32));
        // A few tries to find a spot 0.6 m clear of the path; skip the piece if the room is full.
        for _ in 0..20 {
            let c = Vec2::new(b.rng.gen_range(room_min.x..room_max.x), b.rng.gen_range(room_min.y..room_max.y));
            let (fmin, fmax) = (c - Vec2::new(w, d) / 2.0, c + Vec2::new(w, d) / 2.0);
            let clear = path_xy.iter().all(|p| {
                let q = p.clamp(fmin, fmax);
                q.distance(*p) > 0.6
            });
            if clear && fmin.cmpge(room_min).all() && fmax.cmple(room_max).all() {
                let top = Vec3::new(fmin.x, fmin.y, z0 + height);
                let density = b.rng.gen_range(400.0..1000.0);
                b.rect(top, Vec3::X * w, Vec3::Y * d, density);
                for corner_xy in [fmin, Vec2::new(fmax.x, fmin.y), fmax, Vec2::new(fmin.x, fmax.y)] {
                    for _ in 0..(height * 200.0) as usize {
                        let z = b.rng.gen_range(0.0..height);
                        b.push(Vec3::new(corner_xy.x, corner_xy.y, z0 + z), false);
                    }
                }
                furniture.push(Furniture { kind, min: [fmin.x, fmin.y, z0], max: [fmax.x, fmax.y, z0 + height] });
                break;
            }
        }
    }

    // Outliers through the room volume.
    let n_out = (b.out.positions.len() as f32 * 0.06) as usize;
    for _ in 0..n_out {
        let p = Vec3::new(
            b.rng.gen_range(room_min.x..room_max.x),
            b.rng.gen_range(room_min.y..room_max.y),
            z0 + b.rng.gen_range(0.0..wall_height),
        );
        b.push(p, true);
    }
    let mut prop_points = 0;
    if !props.is_empty() {
        let keep = b.rng.gen_range(0.10..0.20f32);
        for p in props {
            if b.rng.gen::<f32>() < keep {
                b.push(*p, false);
                prop_points += 1;
            }
        }
    }
    let points = b.out.positions.len();
    let desc = SceneDescription {
        floor_z,
        room_min: room_min.to_array(),
        room_max: room_max.to_array(),
        wall_height,
        furniture,
        points,
        prop_points,
    };
    (b.out, desc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn floor_points_sit_at_the_floor_and_furniture_avoids_the_path() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let path: Vec<Vec2> = (0..100).map(|i| Vec2::new(i as f32 * 0.03, 0.0)).collect();
        let heads: Vec<Vec3> = path.iter().map(|p| p.extend(1.6)).collect();
        let (pts, desc) = synthesize(&mut rng, &path, &heads, -1.3, &[]);
        assert!(pts.positions.len() > 1000, "{}", pts.positions.len());
        // Most points that pass the default filter near the floor are within 5 cm of it.
        let pass: Vec<usize> =
            (0..pts.positions.len()).filter(|&i| pts.inv_dist_std[i] < 0.001 && pts.dist_std[i] < 0.05).collect();
        let frac = pass.len() as f32 / pts.positions.len() as f32;
        assert!((0.1..0.35).contains(&frac), "{frac}");
        let near_floor = pass.iter().filter(|&&i| (pts.positions[i].z + 1.3).abs() < 0.05).count();
        assert!(near_floor > 300, "{near_floor}");
        for f in &desc.furniture {
            for p in &path {
                let q = p.clamp(Vec2::new(f.min[0], f.min[1]), Vec2::new(f.max[0], f.max[1]));
                assert!(q.distance(*p) > 0.6);
            }
        }
        // Deterministic for a seed.
        let (again, _) = synthesize(&mut ChaCha8Rng::seed_from_u64(7), &path, &heads, -1.3, &[]);
        assert_eq!(again.positions, pts.positions);
    }
}
