"""Damped least-squares inverse kinematics with a null-space pull to a rest posture.

dm_control's ``qpos_from_site_pose`` solves the same problem but leaves the
redundant (seventh) degree of freedom free, so the elbow drifts along a long
trajectory; pulling the null space towards a rest posture keeps it put.
"""

from __future__ import annotations

import mujoco
import numpy as np


class IKError(RuntimeError):
    """The target pose could not be reached within tolerance."""


class ArmIK:
    """IK for one site over a set of hinge joints of a model.

    Works on a private MjData so solving never disturbs the simulation.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        site: str,
        joints: list[str],
        rest: np.ndarray,
        damping: float = 1e-3,
        null_gain: float = 0.2,
    ):
        self.model = model
        self.data = mujoco.MjData(model)
        self.site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        if self.site_id < 0:
            raise ValueError(f"site {site!r} not in model")
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joints]
        if min(ids) < 0:
            raise ValueError(f"joints {joints} not all in model")
        self.qpos_idx = np.array([model.jnt_qposadr[i] for i in ids])
        self.dof_idx = np.array([model.jnt_dofadr[i] for i in ids])
        self.lower = model.jnt_range[ids, 0].copy()
        self.upper = model.jnt_range[ids, 1].copy()
        self.rest = np.asarray(rest, dtype=float)
        self.damping = damping
        self.null_gain = null_gain
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    def forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Site position (3,) and rotation matrix (3, 3) at joint angles ``q``."""
        self.data.qpos[self.qpos_idx] = q
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self.site_id].copy(), self.data.site_xmat[self.site_id].reshape(3, 3).copy()

    def solve(
        self,
        pos: np.ndarray,
        rot: np.ndarray,
        q_init: np.ndarray,
        max_iters: int = 200,
        pos_tol: float = 2e-4,
        rot_tol: float = 2e-3,
        raise_on_fail: bool = True,
    ) -> np.ndarray:
        """Joint angles placing the site at ``pos`` with orientation ``rot``."""
        q = np.clip(np.asarray(q_init, dtype=float).copy(), self.lower, self.upper)
        target_quat = np.empty(4)
        mujoco.mju_mat2Quat(target_quat, np.asarray(rot, dtype=float).reshape(9))
        site_quat, neg, diff, err = np.empty(4), np.empty(4), np.empty(4), np.empty(6)
        n = len(q)
        for _ in range(max_iters):
            self.data.qpos[self.qpos_idx] = q
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_comPos(self.model, self.data)
            err[:3] = pos - self.data.site_xpos[self.site_id]
            mujoco.mju_mat2Quat(site_quat, self.data.site_xmat[self.site_id])
            mujoco.mju_negQuat(neg, site_quat)
            mujoco.mju_mulQuat(diff, target_quat, neg)
            mujoco.mju_quat2Vel(err[3:], diff, 1.0)
            if np.linalg.norm(err[:3]) < pos_tol and np.linalg.norm(err[3:]) < rot_tol:
                return q
            mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.site_id)
            jac = np.vstack([self._jacp[:, self.dof_idx], self._jacr[:, self.dof_idx]])
            jjt = jac @ jac.T + self.damping * np.eye(6)
            dq = jac.T @ np.linalg.solve(jjt, err)
            # Motion in the Jacobian's null space (exact pseudo-inverse: a damped one
            # leaks into the task and leaves a steady error) pulls towards the rest
            # posture without moving the site.
            dq += (np.eye(n) - np.linalg.pinv(jac) @ jac) @ (self.null_gain * (self.rest - q))
            step = np.linalg.norm(dq)
            if step > 0.5:  # keep each Newton step small; large ones overshoot near limits
                dq *= 0.5 / step
            q = np.clip(q + dq, self.lower, self.upper)
        if raise_on_fail:
            raise IKError(
                f"IK did not converge: position error {np.linalg.norm(err[:3]):.4f} m, "
                f"rotation error {np.linalg.norm(err[3:]):.4f} rad at target {np.round(pos, 3)}"
            )
        return q


def gripper_down(yaw: float) -> np.ndarray:
    """Rotation of a hand pointing straight down whose fingers close along ``yaw``.

    Columns are the hand's axes in the world: z points down, y (the closing axis)
    is horizontal at angle ``yaw``.
    """
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[-s, c, 0.0], [c, s, 0.0], [0.0, 0.0, -1.0]])
