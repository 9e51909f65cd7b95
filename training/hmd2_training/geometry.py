"""Geometry helpers the training code needs (6D decoding for losses, FK for position losses).

Conventions match hmd2-core (checked by tests/test_golden.py against ``tests/golden/``):
6D = first two columns of R, stored [r00, r10, r20, r01, r11, r21]; Gram-Schmidt decoding;
quaternions named by order (xyzw or wxyz); FK G_j = G_parent (T(offset_j) R_j).
Works on numpy arrays with any leading batch shape.
"""
import numpy as np


def quat_xyzw_to_matrix(q):
    """[..., 4] xyzw unit quaternions -> [..., 3, 3] rotation matrices."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - z * w)
    m[..., 0, 2] = 2 * (x * z + y * w)
    m[..., 1, 0] = 2 * (x * y + z * w)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - x * w)
    m[..., 2, 0] = 2 * (x * z - y * w)
    m[..., 2, 1] = 2 * (y * z + x * w)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def matrix_to_rot6d(m):
    """[..., 3, 3] -> [..., 6]: the first two columns, column by column."""
    m = np.asarray(m)
    return np.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1)


def rot6d_to_matrix(r):
    """[..., 6] -> [..., 3, 3] by Gram-Schmidt (c1 = a/|a|; c2 = normalized b - (c1.b) c1; c3 = c1 x c2)."""
    r = np.asarray(r, dtype=np.float64)
    a, b = r[..., 0:3], r[..., 3:6]
    c1 = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b - np.sum(c1 * b, axis=-1, keepdims=True) * c1
    c2 = b / np.linalg.norm(b, axis=-1, keepdims=True)
    c3 = np.cross(c1, c2)
    return np.stack([c1, c2, c3], axis=-1)


def forward_kinematics(parents, offsets, local_rot, root_translation):
    """Global positions and rotations.

    parents: [J] (-1 for the root, parents first); offsets: [J, 3] metres in the parent frame;
    local_rot: [..., J, 3, 3]; root_translation: [..., 3]. Returns (positions [..., J, 3],
    rotations [..., J, 3, 3]).
    """
    local_rot = np.asarray(local_rot, dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.float64)
    J = len(parents)
    rot = [None] * J
    pos = [None] * J
    for j, p in enumerate(parents):
        if p < 0:
            rot[j] = local_rot[..., j, :, :]
            pos[j] = np.asarray(root_translation, dtype=np.float64) + offsets[j]
        else:
            rot[j] = rot[p] @ local_rot[..., j, :, :]
            pos[j] = pos[p] + np.einsum("...ij,j->...i", rot[p], offsets[j])
    return np.stack(pos, axis=-2), np.stack(rot, axis=-3)


def rot6d_to_matrix_torch(r):
    """Torch twin of :func:`rot6d_to_matrix` (differentiable): [..., 6] -> [..., 3, 3]."""
    import torch

    a, b = r[..., 0:3], r[..., 3:6]
    c1 = a / a.norm(dim=-1, keepdim=True).clamp(min=1e-8)
    b = b - (c1 * b).sum(dim=-1, keepdim=True) * c1
    c2 = b / b.norm(dim=-1, keepdim=True).clamp(min=1e-8)
    return torch.stack([c1, c2, torch.linalg.cross(c1, c2, dim=-1)], dim=-1)


def joint_positions_torch(parents, offsets, motion_6d):
    """Joint positions [B, T, J, 3] from local 6D rotations [B, T, J·6] and per-window bone
    offsets [B, J, 3], with the root at its offset (no translation): the same FK as
    :func:`forward_kinematics`, differentiable, for the position loss."""
    import torch

    B, T = motion_6d.shape[:2]
    R = rot6d_to_matrix_torch(motion_6d.view(B, T, len(parents), 6))
    off = offsets[:, None, :, :, None]                     # [B, 1, J, 3, 1]
    rot, pos = [None] * len(parents), [None] * len(parents)
    for j, p in enumerate(parents):
        if p < 0:
            rot[j], pos[j] = R[:, :, j], off[:, :, j, :, 0].expand(B, T, 3)
        else:
            rot[j] = rot[p] @ R[:, :, j]
            pos[j] = pos[p] + (rot[p] @ off[:, :, j])[..., 0]
    return torch.stack(pos, dim=2)
