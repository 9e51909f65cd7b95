//! Every rotation convention hmd2 meets, in one place.
//!
//! - **Matrices** ([`Mat3`]) are column-major (glam): `m.x_axis` is the first column. A rotation
//!   `R_a_b` maps vectors in frame `b` to frame `a`.
//! - **6D** ([`Rot6d`]) is the first two **columns** of the matrix, stored
//!   `[r00, r10, r20, r01, r11, r21]` (Zhou et al.; the paper's definition). Decoding is Gram–Schmidt.
//! - **Quaternions**: glam's [`Quat`] is `x, y, z, w` (xyzw). Files differ: Aria CSVs are xyzw,
//!   Nymeria npz and MVNX are wxyz. Convert only with [`quat_from_xyzw`] / [`quat_from_wxyz`] and
//!   their inverses so the order is named at every boundary.
//! - **Euler** angles as BVH writes them: a channel list such as `Zrotation Xrotation Yrotation`
//!   means `R = Rz(a) · Rx(b) · Ry(c)` (intrinsic, applied in the listed order), angles in degrees
//!   in the file and radians here.

use glam::{EulerRot, Mat3, Quat, Vec3};

/// The 6D rotation representation: first two columns of the rotation matrix,
/// `[r00, r10, r20, r01, r11, r21]`.
pub type Rot6d = [f32; 6];

/// 6D of a rotation matrix (its first two columns).
pub fn rot6d_from_mat3(m: Mat3) -> Rot6d {
    [m.x_axis.x, m.x_axis.y, m.x_axis.z, m.y_axis.x, m.y_axis.y, m.y_axis.z]
}

/// 6D of a unit quaternion.
pub fn rot6d_from_quat(q: Quat) -> Rot6d {
    rot6d_from_mat3(Mat3::from_quat(q))
}

/// Decodes any 6D vector (not necessarily orthonormal) to a rotation matrix by Gram–Schmidt:
/// `c1 = normalize(a)`, `c2 = normalize(b − (c1·b) c1)`, `c3 = c1 × c2`.
///
/// Degenerate input never panics and is decoded deterministically: a zero or non-finite first
/// column becomes +X; a second column parallel to the first (or zero) is replaced by
/// `c1.any_orthonormal_vector()`.
pub fn mat3_from_rot6d(r: &Rot6d) -> Mat3 {
    let a = Vec3::new(r[0], r[1], r[2]);
    let b = Vec3::new(r[3], r[4], r[5]);
    let c1 = a.try_normalize().unwrap_or(Vec3::X);
    let b_perp = b - c1.dot(b) * c1;
    // A second projection ("twice is enough") keeps c2 orthogonal to c1 in f32 even when b is
    // nearly parallel to a.
    let b_perp = b_perp - c1.dot(b_perp) * c1;
    let c2 = match b_perp.try_normalize() {
        Some(v) if b_perp.length() > 1e-6 * b.length().max(1e-30) => v,
        _ => c1.any_orthonormal_vector(),
    };
    let c3 = c1.cross(c2);
    Mat3::from_cols(c1, c2, c3)
}

/// Decodes 6D to a unit quaternion (see [`mat3_from_rot6d`]).
pub fn quat_from_rot6d(r: &Rot6d) -> Quat {
    Quat::from_mat3(&mat3_from_rot6d(r)).normalize()
}

/// Quaternion from `[x, y, z, w]` (Aria CSV order, glam order), normalised.
/// Returns `None` when the norm is below 0.1 or a component is not finite.
pub fn quat_from_xyzw(q: [f32; 4]) -> Option<Quat> {
    let v = Quat::from_xyzw(q[0], q[1], q[2], q[3]);
    let n = v.length();
    (n.is_finite() && n >= 0.1).then(|| v / n)
}

/// Quaternion from `[w, x, y, z]` (Nymeria npz, MVNX order), normalised.
/// Returns `None` when the norm is below 0.1 or a component is not finite.
pub fn quat_from_wxyz(q: [f32; 4]) -> Option<Quat> {
    quat_from_xyzw([q[1], q[2], q[3], q[0]])
}

/// `[x, y, z, w]` of a quaternion.
pub fn quat_to_xyzw(q: Quat) -> [f32; 4] {
    [q.x, q.y, q.z, q.w]
}

/// `[w, x, y, z]` of a quaternion.
pub fn quat_to_wxyz(q: Quat) -> [f32; 4] {
    [q.w, q.x, q.y, q.z]
}

/// A coordinate axis of a BVH rotation channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Axis {
    /// The X axis.
    X,
    /// The Y axis.
    Y,
    /// The Z axis.
    Z,
}

impl Axis {
    /// The axis' unit vector.
    pub fn unit(self) -> Vec3 {
        match self {
            Axis::X => Vec3::X,
            Axis::Y => Vec3::Y,
            Axis::Z => Vec3::Z,
        }
    }
}

/// The order of three rotation channels as written in a BVH file: `[Z, X, Y]` for
/// `Zrotation Xrotation Yrotation`, meaning `R = Rz · Rx · Ry`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct EulerOrder(pub [Axis; 3]);

impl EulerOrder {
    /// The glam intrinsic order with the same meaning, when the three axes are distinct
    /// (every BVH in practice). glam's `EulerRot::ZXY` is `Rz(a)·Rx(b)·Ry(c)`.
    fn glam(self) -> Option<EulerRot> {
        use Axis::*;
        Some(match self.0 {
            [X, Y, Z] => EulerRot::XYZ,
            [X, Z, Y] => EulerRot::XZY,
            [Y, X, Z] => EulerRot::YXZ,
            [Y, Z, X] => EulerRot::YZX,
            [Z, X, Y] => EulerRot::ZXY,
            [Z, Y, X] => EulerRot::ZYX,
            _ => return None,
        })
    }

    /// Rotation from three angles in radians, in the channel order.
    pub fn to_quat(self, angles_rad: [f32; 3]) -> Quat {
        match self.glam() {
            Some(e) => Quat::from_euler(e, angles_rad[0], angles_rad[1], angles_rad[2]),
            // Repeated axes (e.g. `Z X Z`) are legal BVH: compose explicitly.
            None => {
                Quat::from_axis_angle(self.0[0].unit(), angles_rad[0])
                    * Quat::from_axis_angle(self.0[1].unit(), angles_rad[1])
                    * Quat::from_axis_angle(self.0[2].unit(), angles_rad[2])
            }
        }
    }

    /// Angles in radians, in the channel order, that reproduce `q` (for BVH export).
    /// Orders with a repeated axis are not supported for export and return `None`.
    pub fn from_quat(self, q: Quat) -> Option<[f32; 3]> {
        let (a, b, c) = q.to_euler(self.glam()?);
        Some([a, b, c])
    }
}

/// The angle (radians, in [0, π]) of the rotation taking `a` to `b`. Accurate near zero, unlike
/// an `acos` of the dot product.
pub fn angle_between_rad(a: Quat, b: Quat) -> f32 {
    let d = a.inverse() * b;
    2.0 * Vec3::new(d.x, d.y, d.z).length().atan2(d.w.abs())
}

/// Rotation about world Z (yaw) by `yaw_rad`, counter-clockwise seen from above.
pub fn yaw_quat(yaw_rad: f32) -> Quat {
    Quat::from_rotation_z(yaw_rad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn any_quat() -> impl Strategy<Value = Quat> {
        (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0)
            .prop_filter("non-zero", |(x, y, z, w)| x * x + y * y + z * z + w * w > 0.01)
            .prop_map(|(x, y, z, w)| Quat::from_xyzw(x, y, z, w).normalize())
    }

    fn mat_close(a: Mat3, b: Mat3, tol: f32) -> bool {
        (a - b).to_cols_array().iter().all(|v| v.abs() <= tol)
    }

    #[test]
    fn six_d_is_first_two_columns() {
        let q = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2);
        let r = rot6d_from_quat(q);
        // Rz(90°): first column = (0, 1, 0), second = (-1, 0, 0).
        let expect = [0.0, 1.0, 0.0, -1.0, 0.0, 0.0];
        for (a, b) in r.iter().zip(expect) {
            assert!((a - b).abs() < 1e-6, "{r:?}");
        }
    }

    #[test]
    fn gram_schmidt_of_skewed_input() {
        // c1 = (2,0,0) → X; b = (1,1,0) → minus its X part → Y; c3 = Z.
        let m = mat3_from_rot6d(&[2.0, 0.0, 0.0, 1.0, 1.0, 0.0]);
        assert!(mat_close(m, Mat3::IDENTITY, 1e-6));
    }

    #[test]
    fn degenerate_6d_is_deterministic_rotation() {
        for r in [[0.0; 6], [1.0, 0.0, 0.0, 2.0, 0.0, 0.0], [f32::NAN; 6], [0.0, 0.0, 1.0, 0.0, 0.0, -1e-12]] {
            let m = mat3_from_rot6d(&r);
            assert!((m.determinant() - 1.0).abs() < 1e-5, "{r:?} -> {m:?}");
            assert!(mat_close(m.transpose() * m, Mat3::IDENTITY, 1e-5));
            assert_eq!(m, mat3_from_rot6d(&r));
        }
    }

    #[test]
    fn quaternion_orders() {
        let q = quat_from_wxyz([0.5, 0.5, 0.5, 0.5]).unwrap();
        assert_eq!(quat_to_xyzw(q), [0.5, 0.5, 0.5, 0.5]);
        let q = quat_from_wxyz([1.0, 0.0, 0.0, 0.0]).unwrap();
        assert_eq!(q, Quat::IDENTITY);
        let q = quat_from_xyzw([0.0, 0.0, 0.0, 2.0]).unwrap();
        assert_eq!(q, Quat::IDENTITY);
        assert_eq!(quat_to_wxyz(Quat::from_xyzw(0.1, 0.2, 0.3, 0.4)), [0.4, 0.1, 0.2, 0.3]);
        assert!(quat_from_wxyz([0.0, 0.0, 0.05, 0.0]).is_none());
        assert!(quat_from_xyzw([f32::NAN, 0.0, 0.0, 1.0]).is_none());
    }

    #[test]
    fn euler_matches_explicit_product() {
        use Axis::*;
        let orders = [[Z, X, Y], [X, Y, Z], [Z, Y, X], [Y, X, Z], [Y, Z, X], [X, Z, Y]];
        let angles = [0.3f32, -0.7, 1.1];
        for axes in orders {
            let q = EulerOrder(axes).to_quat(angles);
            let explicit = Quat::from_axis_angle(axes[0].unit(), angles[0])
                * Quat::from_axis_angle(axes[1].unit(), angles[1])
                * Quat::from_axis_angle(axes[2].unit(), angles[2]);
            assert!(crate::rotation::angle_between_rad(q, explicit) < 1e-5, "{axes:?}");
        }
        // Repeated axes compose explicitly.
        let q = EulerOrder([Z, X, Z]).to_quat([0.5, 0.0, 0.25]);
        assert!(q.dot(Quat::from_rotation_z(0.75)).abs() > 1.0 - 1e-6);
    }

    proptest! {
        #[test]
        fn rot6d_round_trip(q in any_quat()) {
            let back = quat_from_rot6d(&rot6d_from_quat(q));
            prop_assert!(crate::rotation::angle_between_rad(back, q) < 1e-5);
        }

        #[test]
        fn rot6d_decodes_noisy_input_to_rotation(q in any_quat(), n in prop::array::uniform6(-0.2f32..0.2), s in 0.2f32..5.0) {
            let mut r = rot6d_from_quat(q);
            for (v, e) in r.iter_mut().zip(n) { *v = *v * s + e; }
            let m = mat3_from_rot6d(&r);
            prop_assert!((m.determinant() - 1.0).abs() < 1e-4);
            prop_assert!(mat_close(m.transpose() * m, Mat3::IDENTITY, 1e-4));
            // The first column keeps the direction of the input's first column.
            let a = Vec3::new(r[0], r[1], r[2]).normalize();
            prop_assert!(m.x_axis.dot(a) > 1.0 - 1e-4);
        }

        #[test]
        fn euler_round_trip(q in any_quat(), k in 0usize..6) {
            use Axis::*;
            let orders = [[Z, X, Y], [X, Y, Z], [Z, Y, X], [Y, X, Z], [Y, Z, X], [X, Z, Y]];
            let o = EulerOrder(orders[k]);
            let back = o.to_quat(o.from_quat(q).unwrap());
            // Near gimbal lock angles are not unique, but the rotation is.
            prop_assert!(crate::rotation::angle_between_rad(back, q) < 1e-3);
        }

        #[test]
        fn near_singular_6d(q in any_quat(), eps in 1e-7f32..1e-3) {
            // Second column almost parallel to the first.
            let m = Mat3::from_quat(q);
            let b = m.x_axis + eps * m.y_axis;
            let r = [m.x_axis.x, m.x_axis.y, m.x_axis.z, b.x, b.y, b.z];
            let d = mat3_from_rot6d(&r);
            prop_assert!((d.determinant() - 1.0).abs() < 1e-3);
            prop_assert!(d.x_axis.is_finite() && d.y_axis.is_finite() && d.z_axis.is_finite());
        }
    }
}
