"""Left-right mirroring of training windows: a data augmentation that doubles the motions.

The mirror is the reflection ``S = diag(1, −1, 1)`` of a window's canonical frame (docs/design.md §2.3:
+X is the first frame's heading, +Y left, +Z up). Mirroring the world across that plane maps the
canonical frame of a window onto the canonical frame of the mirrored window, so each exported
tensor has a closed-form mirror; nothing is recomputed from the raw data:

- **Head features** (hmd2-core, 18 values): positions and velocities ``v → S v``; rotations (the
  head rotation and the frame-to-frame rotation, head convention +X forward, +Y left)
  ``R → S R S``, i.e. 6D ``[r00, r10, r20, r01, r11, r21] → [r00, −r10, r20, −r01, r11, −r21]``.
- **Voxel grids**: the cube's yaw frame is mirrored with the head, and its voxel centres are
  symmetric in y, so the grid is flipped along its j (= yaw-frame y) axis.
- **Body**: joint ``j`` of the mirrored body takes the place of its partner ``m(j)`` (``_L`` ↔
  ``_R``): ``G'_j = S G_{m(j)} P_j``, with ``P_j`` the reflection between the two joints' local
  frames (a signed permutation with det −1: this rig's left and right joint frames differ by axis
  flips, see :func:`estimate_reflections`; the head joint's follows the head frame, see
  :meth:`Mirror.from_split`). Hence local rotations ``L'_c = P_pᵀ L_{m(c)} P_c``
  (``p`` the parent), the root's canonical orientation ``S R_root P_root``, and the subject's bone
  offsets ``o'_c = P_pᵀ o_{m(c)}``. Joint positions are then exactly ``S p_{m(j)}`` for any ``P``
  that is a reflection; ``P`` only decides how the twist about a bone is read, and is estimated
  once from the training split.

tests/test_golden.py proves the head-feature rule against the engine's golden features;
tests/test_smoke.py::test_mirror_of_real_windows proves the body rule against the FK on real windows.
"""
import numpy as np

from .geometry import forward_kinematics, matrix_to_rot6d, quat_xyzw_to_matrix, rot6d_to_matrix

S = np.diag([1.0, -1.0, 1.0])
# Sign of each head-feature dimension under the mirror: position, rotation 6D, velocity, Δrotation 6D.
HEAD_FEATURE_SIGNS = np.array([1, -1, 1] + [1, -1, 1, -1, 1, -1] + [1, -1, 1] + [1, -1, 1, -1, 1, -1],
                              dtype=np.float32)


def joint_mirror_map(names):
    """Index of each joint's left-right partner (itself for the spine): ``_L`` ↔ ``_R`` suffixes."""
    index = {n: i for i, n in enumerate(names)}
    out = []
    for n in names:
        partner = n[:-2] + "_R" if n.endswith("_L") else n[:-2] + "_L" if n.endswith("_R") else n
        if partner not in index:
            raise ValueError(f"joint {n!r} has no mirror partner {partner!r} in the skeleton")
        out.append(index[partner])
    return np.array(out)


def nearest_signed_permutation(a):
    """The signed permutation matrix nearest a 3×3 matrix (largest |entry| per row, distinct columns)."""
    out = np.zeros((3, 3))
    used = set()
    for r in np.argsort(-np.abs(a).max(1)):
        c = max((c for c in range(3) if c not in used), key=lambda c: abs(a[r, c]))
        used.add(c)
        out[r, c] = np.sign(a[r, c]) or 1.0
    return out


def estimate_reflections(motion_6d, parents, names):
    """``P_j`` [J, 3, 3] from poses [N, J·6] given in the canonical frame at the frame where it is
    defined (a window's first frame, where the body faces about +X): the signed permutation nearest
    the mean of ``G_{m(j)}ᵀ S G_j``, which is ``P_j`` exactly for a left-right symmetric pose.
    Raises when the estimate is not a consistent reflection (det −1, ``P_{m(j)} = P_jᵀ``)."""
    J = len(parents)
    R = rot6d_to_matrix(np.asarray(motion_6d, dtype=np.float64).reshape(-1, J, 6))
    _, G = forward_kinematics(parents, np.zeros((J, 3)), R, np.zeros(R.shape[:-3] + (3,)))
    m = joint_mirror_map(names)
    P = np.stack([nearest_signed_permutation(np.mean(np.swapaxes(G[:, m[j]], -1, -2) @ S @ G[:, j], 0))
                  for j in range(J)])
    for j in range(J):
        if not np.isclose(np.linalg.det(P[j]), -1.0):
            raise ValueError(f"mirror of joint {names[j]!r}: estimate is a rotation, not a reflection")
        if not np.allclose(P[m[j]], P[j].T):
            raise ValueError(f"mirror of joints {names[j]!r}/{names[m[j]]!r}: estimates disagree")
    return P


class Mirror:
    """The mirror of one skeleton's tensors (see the module docs)."""

    def __init__(self, parents, names, P):
        self.parents = list(parents)
        self.m = joint_mirror_map(names)
        self.P = np.asarray(P, dtype=np.float64)

    @classmethod
    def from_split(cls, split, windows: int = 4000, seed: int = 0):
        """Estimates ``P`` on (a sample of) a split's first frames."""
        rng = np.random.default_rng(seed)
        idx = np.sort(rng.choice(len(split), size=min(windows, len(split)), replace=False))
        sk = split.skeleton
        P = estimate_reflections(np.asarray(split.motion[idx, 0]), sk["parents"], sk["names"])
        if "head_frame_xyzw" in sk:
            # The head features are the head joint's pose times the head frame R_jh, mirrored as
            # S R S; the head joint's exact reflection is then R_jh S R_jhᵀ (R_jh is the mean over
            # the reference walks, a few degrees off the rig's axes, so not a signed permutation).
            R_jh = quat_xyzw_to_matrix(np.array(sk["head_frame_xyzw"]))
            P[sk["groups"]["head"]] = R_jh @ S @ R_jh.T
        return cls(sk["parents"], sk["names"], P)

    @staticmethod
    def head_features(head):
        """[..., 18] → mirrored head features."""
        return head * HEAD_FEATURE_SIGNS

    def motion(self, motion_6d):
        """[..., J·6] local 6D rotations (root: canonical orientation) → mirrored, same layout."""
        J = len(self.parents)
        shape = motion_6d.shape
        L = rot6d_to_matrix(np.asarray(motion_6d).reshape(*shape[:-1], J, 6))
        out = np.empty_like(L)
        for c, p in enumerate(self.parents):
            src = L[..., self.m[c], :, :]
            out[..., c, :, :] = (S if p < 0 else self.P[p].T) @ src @ self.P[c]
        return matrix_to_rot6d(out).reshape(shape).astype(np.float32)

    def offsets(self, offsets):
        """[..., J, 3] bone offsets (m, parent frame) → the mirrored subject's."""
        o = np.asarray(offsets, dtype=np.float64)[..., self.m, :]
        R = np.stack([S if p < 0 else self.P[p].T for p in self.parents])  # [J, 3, 3]
        return np.einsum("jab,...jb->...ja", R, o).astype(np.float32)

    @staticmethod
    def voxels(voxels):
        """[..., 10, 10, 10] grids ([i][j][k] = yaw-frame x, y, z) → mirrored (j flipped)."""
        return np.flip(voxels, axis=-2)
