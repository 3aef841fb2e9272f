"""A tree of one-degree-of-freedom joints as read-only arrays, for the compiled dynamics.

:func:`tree_plan` reads a Pinocchio model (through
:func:`kneeopt.leg.batch_dynamics.rnea_plan`, so the same joints are accepted and refused)
into a :class:`TreePlan`: named arrays indexed by Pinocchio joint id, every vector of joint
``j`` in its working frame W_j — the joint frame's origin with the joint axis along
``sign · e_k`` (W_j = the joint frame for an axis along ±x, ±y or ±z) — and the flags that
let :mod:`kneeopt.leg.compiled_dynamics` skip work (identity placements, massless subtrees,
joints without angular motion). Plain numpy, so that a leg's plan is built (about 1 ms) without
loading numba.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from kneeopt.leg.batch_dynamics import RneaPlan, rnea_plan


class TreePlan(NamedTuple):
    """A tree of 1-DoF joints as read-only arrays indexed by Pinocchio joint id (row 0: the
    universe). Every vector of joint ``j`` is in its working frame W_j (module docstring).

    Attributes
    ----------
    nv, njoints : int
        As the Pinocchio model (``njoints`` counts the universe).
    parent : ndarray (njoints,) int64
        Parent joint id (−1 for the universe).
    iv : ndarray (njoints,) int64
        Velocity (= configuration) index (−1 for the universe).
    revolute : ndarray (njoints,) bool
        Revolute (True) or prismatic joint.
    axis_index, axis_sign : ndarray (njoints,) int64, float64
        The joint axis is ``axis_sign · e_{axis_index}`` in W_j.
    axis : ndarray (njoints, 3)
        Unit joint axis in the joint's own (Pinocchio) frame.
    working : ndarray (njoints, 3, 3)
        Rotation of W_j in the joint frame (``u_joint = working @ u_W``; identity when the
        axis is ±e_k).
    rotation : ndarray (njoints, 3, 3)
        Rotation of W_j at q = 0 in the parent's W frame (``u_parent = rotation @ u_child``).
    translation : ndarray (njoints, 3)
        Origin of joint ``j`` at q = 0 in the parent's W frame, m.
    has_rotation, has_translation : ndarray (njoints,) bool
        ``rotation`` is not the identity, ``translation`` is not zero.
    mass : ndarray (njoints,)
        Body mass, kg (0: massless, no inertial force).
    lever : ndarray (njoints, 3)
        Centre of mass in W_j, m.
    inertia : ndarray (njoints, 3, 3)
        Rotational inertia about the centre of mass, W_j axes, kg·m².
    inertia_diagonal : ndarray (njoints,) bool
        ``inertia`` is diagonal.
    angular_zero : ndarray (njoints,) bool
        The joint's angular velocity and acceleration are identically zero (only prismatic
        joints between it and the universe, no angular gravity).
    subtree_mass : ndarray (njoints,) bool
        The joint's body or one beyond it has mass.
    ancestors : ndarray (njoints, njoints) bool
        Row j: the joints on the path from the universe (excluded) to j (included).
    gravity : ndarray (6,)
        ``model.gravity`` [linear (m/s²); angular (rad/s²)], world frame.
    """

    nv: int
    njoints: int
    parent: np.ndarray
    iv: np.ndarray
    revolute: np.ndarray
    axis_index: np.ndarray
    axis_sign: np.ndarray
    axis: np.ndarray
    working: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    has_rotation: np.ndarray
    has_translation: np.ndarray
    mass: np.ndarray
    lever: np.ndarray
    inertia: np.ndarray
    inertia_diagonal: np.ndarray
    angular_zero: np.ndarray
    subtree_mass: np.ndarray
    ancestors: np.ndarray
    gravity: np.ndarray


def read_only(a):
    """A read-only copy of ``a``."""
    a = np.array(a)
    a.flags.writeable = False
    return a


def _joint_columns(rp: RneaPlan) -> dict:
    """Per-joint constants of ``rp`` by joint id (row 0 the universe, W_0 = world): the
    joint's own columns and, in W frames, placement rotation and translation (parent's W),
    lever and inertia (W_j)."""
    nj = rp.njoints
    col = {"parent": np.full(nj, -1), "iv": np.full(nj, -1), "revolute": np.zeros(nj, bool),
           "axis_index": np.zeros(nj, int), "axis_sign": np.ones(nj), "mass": np.zeros(nj),
           "axis": np.zeros((nj, 3)), "working": np.tile(np.eye(3), (nj, 1, 1)),
           "rotation": np.tile(np.eye(3), (nj, 1, 1)), "translation": np.zeros((nj, 3)),
           "lever": np.zeros((nj, 3)), "inertia": np.zeros((nj, 3, 3))}
    for jp in rp.joints:
        j, post = jp.id, np.eye(3) if jp.post is None else jp.post
        up = col["working"][jp.parent].T               # parent joint frame -> parent's W
        for name, value in (("parent", jp.parent), ("iv", jp.iv), ("revolute", jp.revolute),
                            ("axis_index", jp.k), ("axis_sign", jp.sign), ("mass", jp.mass),
                            ("axis", jp.axis), ("working", post),
                            ("rotation", up @ (np.eye(3) if jp.pre is None else jp.pre)),
                            ("translation", up @ (np.zeros(3) if jp.offset is None
                                                  else jp.offset)),
                            ("lever", post.T @ jp.lever),
                            ("inertia", post.T @ jp.inertia @ post)):
            col[name][j] = value
    return col


def _tree_flags(col: dict, angular_gravity) -> dict:
    """What the kernels skip, by joint id: identity rotations, zero translations, diagonal
    inertias, joints without angular motion, subtrees without mass; and the ancestors."""
    parent, nj = col["parent"], col["parent"].size
    flags = {"has_rotation": np.array([not np.array_equal(r, np.eye(3))
                                       for r in col["rotation"]]),
             "has_translation": col["translation"].any(axis=1),
             "inertia_diagonal": np.array([np.array_equal(i, np.diag(np.diag(i)))
                                           for i in col["inertia"]]),
             "angular_zero": np.zeros(nj, bool), "subtree_mass": col["mass"] > 0,
             "ancestors": np.zeros((nj, nj), bool)}
    flags["angular_zero"][0] = not np.any(angular_gravity)
    for j in range(1, nj):
        flags["angular_zero"][j] = flags["angular_zero"][parent[j]] and not col["revolute"][j]
        flags["ancestors"][j] = flags["ancestors"][parent[j]]
        flags["ancestors"][j, j] = True
    for j in range(nj - 1, 0, -1):
        flags["subtree_mass"][parent[j]] |= flags["subtree_mass"][j]
    return flags


def tree_plan(model, rnea: RneaPlan | None = None) -> TreePlan:
    """Read a Pinocchio model of 1-DoF joints into a :class:`TreePlan` (build once).

    The constants come from :func:`kneeopt.leg.batch_dynamics.rnea_plan` (``rnea``: that
    plan of ``model`` if already built).

    Raises
    ------
    LegModelError
        A joint that is not a one-DoF revolute or prismatic joint, as ``rnea_plan``.
    """
    rp = rnea_plan(model) if rnea is None else rnea
    col = _joint_columns(rp)
    arrays = {**col, **_tree_flags(col, rp.gravity[3:]), "gravity": rp.gravity}
    return TreePlan(nv=rp.nv, njoints=rp.njoints,
                    **{name: read_only(value) for name, value in arrays.items()})
