"""The Python helpers compute what hmd2-core computes (golden files from `hmd2 golden`)."""
import json
import pathlib

import numpy as np
import pytest

from hmd2_training import geometry as g

GOLDEN = pathlib.Path(__file__).resolve().parents[2] / "tests" / "golden"


def load(name):
    return json.loads((GOLDEN / f"{name}.json").read_text())


def test_quaternion_orders_and_6d():
    for case in load("rotations")["quaternions"]:
        xyzw, wxyz = np.array(case["xyzw"]), np.array(case["wxyz"])
        np.testing.assert_allclose(wxyz, np.roll(xyzw, 1), atol=1e-7)
        m = g.quat_xyzw_to_matrix(xyzw)
        np.testing.assert_allclose(m, case["matrix_rows"], atol=2e-6)
        np.testing.assert_allclose(g.matrix_to_rot6d(m), case["rot6d"], atol=2e-6)


def test_gram_schmidt_decoding():
    for case in load("rotations")["decode_6d"]:
        np.testing.assert_allclose(g.rot6d_to_matrix(case["rot6d"]), case["matrix_rows"], atol=2e-6)


def test_euler_as_bvh_writes_it():
    def axis_rot(axis, a):
        c, s = np.cos(a), np.sin(a)
        return {"X": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
                "Y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
                "Z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]

    for case in load("rotations")["euler"]:
        m = np.eye(3)
        for axis, a in zip(case["order"], case["angles_rad"]):
            m = m @ axis_rot(axis, a)
        np.testing.assert_allclose(m, g.quat_xyzw_to_matrix(case["xyzw"]), atol=2e-6)


def test_forward_kinematics_and_stitching():
    k = load("kinematics")
    parents, offsets = k["skeleton"]["parents"], np.array(k["skeleton"]["offsets"])
    head = k["skeleton"]["names"].index("Head")
    for f in k["frames"]:
        local = g.quat_xyzw_to_matrix(np.array(f["local_xyzw"]))
        pos, rot = g.forward_kinematics(parents, offsets, local, f["root_translation"])
        # After stitching, FK from the stitched root reproduces the stitched positions, and the head
        # sits at the measured head with the measured rotation.
        stitched = np.array(f["stitched_positions"])
        pos2, rot2 = g.forward_kinematics(parents, offsets, local, stitched[0] - offsets[0])
        np.testing.assert_allclose(pos2, stitched, atol=2e-5)
        np.testing.assert_allclose(stitched[head], f["T_world_head"]["translation"], atol=2e-5)
        np.testing.assert_allclose(rot2[head], g.quat_xyzw_to_matrix(f["T_world_head"]["xyzw"]), atol=2e-5)
        # Before stitching the body differs from the stitched one by a pure translation (below the head).
        delta = stitched[0] - np.array(f["fk_positions"])[0]
        np.testing.assert_allclose(np.array(f["fk_positions"])[:head] + delta, stitched[:head], atol=2e-5)



def test_torch_joint_positions_match_the_engine_fk():
    # The position loss's FK (torch) against the engine's stitched bodies: equal relative to the head.
    torch = pytest.importorskip("torch")
    k = load("kinematics")
    parents, offsets = k["skeleton"]["parents"], np.array(k["skeleton"]["offsets"])
    head = k["skeleton"]["names"].index("Head")
    for f in k["frames"]:
        r6 = g.matrix_to_rot6d(g.quat_xyzw_to_matrix(np.array(f["local_xyzw"])))
        pos = g.joint_positions_torch(parents, torch.tensor(offsets)[None], torch.tensor(r6).reshape(1, 1, -1))[0, 0]
        stitched = np.array(f["stitched_positions"])
        np.testing.assert_allclose((pos - pos[head]).numpy(), stitched - stitched[head], atol=5e-5)

def test_head_features_definition():
    k = load("features")
    fps = k["fps"]
    R = g.quat_xyzw_to_matrix(np.array([t["xyzw"] for t in k["T_world_head"]]))
    p = np.array([t["translation"] for t in k["T_world_head"]])
    yaw0 = k["canonical_frame"]["yaw_rad"]
    # The first frame's forward axis is level enough here for the plain heading rule.
    assert np.isclose(yaw0, np.arctan2(R[0, 1, 0], R[0, 0, 0]), atol=1e-6)
    c, s = np.cos(-yaw0), np.sin(-yaw0)
    Rc = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    pc = (p - p[0]) @ Rc.T
    rc = Rc @ R
    vel = np.diff(pc, axis=0) * fps
    vel = np.concatenate([vel[:1], vel])
    rel = np.einsum("tji,tjk->tik", rc[:-1], rc[1:])
    rel = np.concatenate([rel[:1], rel])
    expect = np.concatenate([pc, g.matrix_to_rot6d(rc), vel, g.matrix_to_rot6d(rel)], axis=-1)
    np.testing.assert_allclose(np.array(k["features"]), expect, atol=5e-4)


def test_mirrored_head_features_are_the_features_of_the_mirrored_poses():
    """mirror.HEAD_FEATURE_SIGNS applied to the engine's features equals the feature definition
    (checked above against the engine) applied to the mirrored head poses (S p, S R S)."""
    from hmd2_training.mirror import S, Mirror

    k = load("features")
    R = S @ g.quat_xyzw_to_matrix(np.array([t["xyzw"] for t in k["T_world_head"]])) @ S
    p = np.array([t["translation"] for t in k["T_world_head"]]) @ S
    yaw0 = np.arctan2(R[0, 1, 0], R[0, 0, 0])
    assert np.isclose(yaw0, -k["canonical_frame"]["yaw_rad"], atol=1e-6)
    c, s = np.cos(-yaw0), np.sin(-yaw0)
    Rc = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    pc, rc = (p - p[0]) @ Rc.T, Rc @ R
    vel = np.diff(pc, axis=0) * k["fps"]
    rel = np.einsum("tji,tjk->tik", rc[:-1], rc[1:])
    expect = np.concatenate([pc, g.matrix_to_rot6d(rc), np.concatenate([vel[:1], vel]),
                             g.matrix_to_rot6d(np.concatenate([rel[:1], rel]))], axis=-1)
    mirrored = Mirror.head_features(np.array(k["features"], dtype=np.float32))
    np.testing.assert_allclose(mirrored, expect, atol=5e-4)
    assert not np.allclose(mirrored, np.array(k["features"]), atol=1e-3)  # the mirror changes something
