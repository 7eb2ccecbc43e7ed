import numpy as np
import pytest

from core.skeleton import (
    NTU25,
    SMPL24,
    SMPL24_WITH_TRANSLATION_EDGES,
    Skeleton,
    adjacency_from_edges,
    coarsening_pyramid,
    hop_partitions,
)


def test_ntu25_structure():
    assert NTU25.num_joints == 25
    assert len(NTU25.bones) == 24
    assert NTU25.joint_names[NTU25.parents[NTU25.index("Head")]] == "Neck"
    assert NTU25.joint_names[NTU25.parents[NTU25.index("Neck")]] == "SpineShoulder"
    order = NTU25.topological_order
    assert sorted(order) == list(range(25))
    assert all(order.index(p) < order.index(j) for j, p in NTU25.bones)
    assert set(NTU25.left_joints).isdisjoint(NTU25.right_joints)


def test_ntu25_coarsens_25_11_5_1():
    levels = coarsening_pyramid(NTU25.adjacency())
    assert [len(level.kept) for level in levels] == [11, 5, 1]
    for level in levels:
        np.testing.assert_allclose(level.pooling.sum(1), 1.0, rtol=1e-6)
    # kept vertices are independent in the finer graph
    a = NTU25.adjacency()
    kept = list(levels[0].kept)
    assert a[np.ix_(kept, kept)].sum() == 0


def test_smpl_with_translation_coarsens_to_one():
    a = adjacency_from_edges(25, SMPL24_WITH_TRANSLATION_EDGES)
    sizes = [len(level.kept) for level in coarsening_pyramid(a)]
    assert sizes[-1] == 1 and sizes[0] < 25
    assert SMPL24.num_joints == 24


def test_hop_partitions_match_symmetric_normalisation():
    a = NTU25.adjacency()
    parts = hop_partitions(a)
    assert parts.shape == (2, 25, 25)
    deg = 1 + a.sum(1)
    w, v = 0, 1  # SpineBase - SpineMid
    assert parts[1, w, v] == pytest.approx(1 / np.sqrt(deg[w] * deg[v]))
    assert parts[0, w, w] == pytest.approx(1 / deg[w])
    np.testing.assert_allclose(parts[1], parts[1].T)


def test_from_hierarchy_and_errors():
    sk = Skeleton.from_hierarchy(
        "rig", [("Hips", None), ("LeftLeg", "Hips"), ("RightLeg", "Hips"), ("Spine", "Hips")]
    )
    assert sk.joint_names[0] == "Hips" and sk.parents == (-1, 0, 0, 0)
    assert sk.left_joints == (1,) and sk.right_joints == (2,)
    with pytest.raises(ValueError, match="exactly one root"):
        Skeleton.from_hierarchy("bad", [("a", None), ("b", None)])
    with pytest.raises(ValueError, match="unknown parent"):
        Skeleton.from_hierarchy("bad", [("a", None), ("b", "zzz")])
    with pytest.raises(ValueError, match="cycle"):
        Skeleton("cyc", ("a", "b", "c"), (-1, 2, 1))
    with pytest.raises(KeyError, match="no joint 'Tail'"):
        NTU25.index("Tail")


def test_dict_round_trip():
    assert Skeleton.from_dict(NTU25.to_dict()) == NTU25


def test_side_guessing_from_names():
    names = ["Hips", "LeftArm", "l_knee", "Hand_R", "LHip", "RShoulder", "Lower", "Spine.L"]
    sk = Skeleton.from_hierarchy("rig", [(names[0], None)] + [(n, "Hips") for n in names[1:]])
    left = {sk.joint_names[i] for i in sk.left_joints}
    right = {sk.joint_names[i] for i in sk.right_joints}
    assert left == {"LeftArm", "l_knee", "LHip", "Spine.L"}
    assert right == {"Hand_R", "RShoulder"}
