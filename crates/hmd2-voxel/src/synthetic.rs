//! Seeded synthetic scenes and head walks for tests, examples and benchmarks (not training data:
//! that generator lives with the dataset builder).
//!
//! [`building`] spreads `n` points over an indoor floor plan at a fixed density of
//! [`BUILDING_DENSITY_PER_M2`] points per m² of footprint — about what the real Aria sample has
//! around its walking path — so a bigger scene is a bigger building, not a denser room: floor
//! (50 %), walls on a 5 m room grid (25 %), table tops at 0.75 m (15 %) and the ceiling at 2.7 m
//! (10 %), with 1 cm Gaussian noise. [`walk`] is a head at ~1.6 m walking between random
//! waypoints at 1.2 m/s, turning its head, nodding, and now and then looking straight down.

use glam::{Quat, Vec3};
use hmd2_core::Iso3;

/// Points per m² of footprint in [`building`].
pub const BUILDING_DENSITY_PER_M2: f32 = 500.0;
const ROOM_M: f32 = 5.0;
const CEILING_M: f32 = 2.7;

/// A small deterministic generator (SplitMix64), so scenes never change with a crate version.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// A generator seeded with `seed` (the same seed gives the same sequence).
    pub fn new(seed: u64) -> Self {
        Self(seed ^ 0x5eed_0fb0_d1e5)
    }

    /// The next 64 uniformly distributed bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f32 {
        let u1 = self.unit().max(1e-7);
        let u2 = self.unit();
        (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
    }
}

/// Side (m) of the square footprint of a [`building`] of `n` points.
pub fn building_side_m(n: usize) -> f32 {
    (n as f32 / BUILDING_DENSITY_PER_M2).sqrt().max(2.0)
}

/// `n` points of an indoor scene on `[0, side]²` (see the module docs).
pub fn building(n: usize, seed: u64) -> Vec<Vec3> {
    let side = building_side_m(n);
    let mut rng = Rng::new(seed);
    let rooms = (side / ROOM_M).ceil().max(1.0) as usize;
    // Two tables per room, fixed per seed.
    let tables: Vec<(f32, f32, f32, f32)> = (0..rooms * rooms * 2)
        .map(|t| {
            let (rx, ry) = (((t / 2) % rooms) as f32 * ROOM_M, ((t / 2) / rooms) as f32 * ROOM_M);
            let (w, d) = (rng.range(0.6, 1.6), rng.range(0.5, 1.0));
            (rx + rng.range(0.3, ROOM_M - w - 0.3), ry + rng.range(0.3, ROOM_M - d - 0.3), w, d)
        })
        .collect();
    (0..n)
        .map(|_| {
            let kind = rng.unit();
            let p = if kind < 0.5 {
                Vec3::new(rng.range(0.0, side), rng.range(0.0, side), 0.0)
            } else if kind < 0.75 {
                // A wall on the room grid (x = const or y = const), including the outer walls.
                let line = (rng.unit() * (rooms + 1) as f32).floor().min(rooms as f32) * ROOM_M;
                let line = line.min(side);
                let along = rng.range(0.0, side);
                let z = rng.range(0.0, CEILING_M);
                if rng.unit() < 0.5 {
                    Vec3::new(line, along, z)
                } else {
                    Vec3::new(along, line, z)
                }
            } else if kind < 0.9 {
                let t = tables[(rng.next_u64() % tables.len() as u64) as usize];
                Vec3::new((t.0 + rng.range(0.0, t.2)).min(side), (t.1 + rng.range(0.0, t.3)).min(side), 0.75)
            } else {
                Vec3::new(rng.range(0.0, side), rng.range(0.0, side), CEILING_M)
            };
            p + Vec3::new(rng.normal(), rng.normal(), rng.normal()) * 0.01
        })
        .collect()
}

/// `frames` head poses `T_world_head` at 60 Hz walking inside `[0, side]²`.
pub fn walk(side: f32, frames: usize, seed: u64) -> Vec<Iso3> {
    let mut rng = Rng::new(seed ^ 0xa11c);
    let margin = 0.5f32.min(side / 4.0);
    let pick = |rng: &mut Rng| Vec3::new(rng.range(margin, side - margin), rng.range(margin, side - margin), 0.0);
    let mut pos = pick(&mut rng);
    let mut target = pick(&mut rng);
    let mut heading = 0.0f32;
    let dt = 1.0 / 60.0;
    let phase = rng.range(0.0, 6.0);
    (0..frames)
        .map(|f| {
            let t = f as f32 * dt + phase;
            let to = target - pos;
            if to.length() < 0.2 {
                target = pick(&mut rng);
            } else {
                pos += to.normalize() * (1.2 * dt).min(to.length());
                let want = to.y.atan2(to.x);
                let mut dy = want - heading;
                dy = (dy + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI;
                heading += dy.clamp(-3.0 * dt, 3.0 * dt);
            }
            let look_around = 0.5 * (0.37 * t).sin();
            // Nodding, and every ~20 s a few seconds looking (almost) straight down.
            let down = if (t % 20.0) > 17.0 { 1.45 } else { 0.0 };
            let pitch = 0.25 * (0.9 * t).sin() + down;
            let roll = 0.1 * (1.3 * t).sin();
            let r = Quat::from_rotation_z(heading + look_around)
                * Quat::from_rotation_y(pitch)
                * Quat::from_rotation_x(roll);
            Iso3::new(r, Vec3::new(pos.x, pos.y, 1.6 + 0.02 * (11.0 * t).sin()))
        })
        .collect()
}

/// `n` points uniform in the axis-aligned box `centre ± half` (tests).
pub fn uniform_box(n: usize, centre: Vec3, half: Vec3, seed: u64) -> Vec<Vec3> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|_| centre + Vec3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(-1.0, 1.0)) * half)
        .collect()
}
