"""Frame-by-frame inverse kinematics of the G1 on keypoint targets (Pinocchio, damped least squares).

For each frame, Levenberg-Marquardt steps minimise

    sum_k  w_k^2 |p_k(q) - p*_k|^2  +  sum_r  w_r^2 |log(R*_r R_r(q)^T)|^2  +  w_post^2 |q_j - q_post|^2

over the free-flyer configuration q [36]; each step solves
``(A^T A + lambda I) dq = A^T b`` with A the weighted task Jacobians (world frame) and b the
weighted errors, then ``q <- integrate(q, dq)`` and the joints are clipped to their limits.
A step that raises the cost is rejected and lambda grows tenfold (an accepted one shrinks
it), and no coordinate moves more than ``max_step`` per iteration. A joint at a limit is
held there while the step would push it further out (an active set re-decided every
iteration), so the other joints take over its share of the error instead of fighting the
clip. Each frame starts from the previous frame's solution advanced at its last velocity
(warm start), which is why one to three iterations usually suffice.

Speed: one ``computeJointJacobians`` call per iteration fills ``data.oMi`` and ``data.J``;
this module keeps numpy views onto those Pinocchio buffers (they are updated in place)
and builds every task Jacobian in one vectorised numpy expression, so the per-
iteration Python cost does not grow with the number of keypoints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.motion_retarget.g1_sites import g1_kinematics
from stages.motion_retarget.keypoints import KEYPOINTS, ORIENTED_KEYPOINTS


@dataclass(frozen=True)
class IkSettings:
    """Solver knobs."""

    damping: float = 1e-4
    """Levenberg damping lambda added to A^T A."""
    posture_weight: float = 0.005
    """Weight pulling joints toward the posture (default pose); resolves redundant joints."""
    max_iters: int = 8
    """Iterations per frame after the first."""
    first_frame_iters: int = 200
    """Iterations for the first frame (starts from the default pose)."""
    tol: float = 1e-3
    """Converged when the largest applied step component is below this (rad or m)."""
    cost_rtol: float = 1e-4
    """Also converged when an accepted step lowers the cost by less than this fraction ..."""
    cost_atol: float = 1e-6
    """... or by less than this (weighted m^2: well under a millimetre of any keypoint)."""
    max_step: float = 0.25
    """Largest change of any coordinate in one iteration (rad or m): a trust region."""


class KeypointIK:
    """Damped-least-squares IK of the G1 on a fixed set of position and orientation tasks."""

    def __init__(self, position_keys: list[str], orientation_keys: list[str], lower: np.ndarray,
                 upper: np.ndarray, q_posture: np.ndarray, settings: IkSettings = IkSettings()):
        import pinocchio as pin

        self._pin = pin
        kin = g1_kinematics()
        self.model = kin.model
        """pinocchio.Model (free flyer)."""
        self.data = self.model.createData()
        self.settings = settings
        """Solver knobs."""
        self.position_keys = list(position_keys)
        """Keypoints with a position task, in the order of the K axis of targets."""
        self.orientation_keys = list(orientation_keys)
        """Keypoints with an orientation task, in the order of the R axis of targets."""
        for k in self.orientation_keys:
            if k not in ORIENTED_KEYPOINTS:
                raise ValueError(f"IK: {k!r} cannot have an orientation task (allowed: {ORIENTED_KEYPOINTS})")
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self.q_posture = np.asarray(q_posture, dtype=np.float64)
        nv = self.model.nv
        pidx = [KEYPOINTS.index(k) for k in self.position_keys]
        pjoints = [int(kin.joint_of[i]) for i in pidx]
        rjoints = [kin.rot_joint[k] for k in self.orientation_keys]
        ujoints = sorted(set(pjoints) | set(rjoints))
        self._pu = np.array([ujoints.index(j) for j in pjoints], dtype=np.int64)
        self._ru = np.array([ujoints.index(j) for j in rjoints], dtype=np.int64)
        self._local = kin.local_point[pidx]                                # [K, 3]
        self._rlocal = np.array([kin.rot_local[k] for k in self.orientation_keys]).reshape(-1, 3, 3)
        # Support masks: which velocity dofs move each joint.
        def support(j: int) -> np.ndarray:
            m = np.zeros(nv)
            for a in self.model.supports[j]:
                if a == 0:
                    continue
                iv, n = self.model.idx_vs[a], self.model.nvs[a]
                m[iv:iv + n] = 1.0
            return m
        self._pmask = np.array([support(j) for j in pjoints]).reshape(-1, 1, nv)   # [K, 1, nv]
        self._rmask = np.array([support(j) for j in rjoints]).reshape(-1, 1, nv)   # [R, 1, nv]
        # Prime the buffers, then keep views onto them (Pinocchio updates them in place).
        pin.computeJointJacobians(self.model, self.data, pin.neutral(self.model))
        self._J = self.data.J
        self._Rv = [self.data.oMi[j].rotation for j in ujoints]
        self._tv = [self.data.oMi[j].translation for j in ujoints]
        self._eye = np.eye(nv)
        self._post_diag = np.zeros((nv, nv))
        self._post_diag[6:, 6:] = np.eye(nv - 6) * settings.posture_weight ** 2
        # skew(p) = p @ basis, reshaped to [3, 3].
        self._skew_basis = np.zeros((3, 9))
        self._skew_basis[0, [5, 7]] = [-1.0, 1.0]   # p_x: S[1,2] = -px, S[2,1] = px
        self._skew_basis[1, [2, 6]] = [1.0, -1.0]   # p_y: S[0,2] = py,  S[2,0] = -py
        self._skew_basis[2, [1, 3]] = [-1.0, 1.0]   # p_z: S[0,1] = -pz, S[1,0] = pz
        from scipy.linalg import lapack

        self._dposv = lapack.dposv

    def _residuals(self, q: np.ndarray):
        """FK + Jacobians at q: positions [K,3], rotations [R,3,3], point J [K,3,nv], angular J [3,nv]."""
        self._pin.computeJointJacobians(self.model, self.data, q)
        R = np.array(self._Rv)
        t = np.array(self._tv)
        P = (R[self._pu] @ self._local[:, :, None])[:, :, 0] + t[self._pu]
        J = self._J
        Ja = J[3:].copy()  # J is Pinocchio's buffer, overwritten by the next evaluation
        # Point Jacobian: v(p) = v_O + w x p, i.e. J_lin - skew(p) J_ang (world-frame columns).
        S = (P @ self._skew_basis).reshape(-1, 3, 3)
        Jp = J[:3] - S @ Ja
        Rr = R[self._ru] @ self._rlocal
        return P, Rr, Jp, Ja

    def _cost(self, q: np.ndarray, tp, wp, tr, wr):
        """FK + Jacobians at q, the weighted task errors b, and the total cost (tasks + posture)."""
        P, Rr, Jp, Ja = self._residuals(q)
        b = ((tp - P) * wp[:, None]).reshape(-1)
        if len(Rr):
            er = np.array([self._pin.log3(m) for m in tr @ np.transpose(Rr, (0, 2, 1))]) * wr
            b = np.concatenate([b, er.reshape(-1)])
        dpost = self.q_posture[7:] - q[7:]
        cost = float(b @ b) + self.settings.posture_weight ** 2 * float(dpost @ dpost)
        return cost, b, Jp, Ja

    def solve_frame(self, q: np.ndarray, tp: np.ndarray, wp: np.ndarray, tr: np.ndarray, wr: np.ndarray,
                    iters: int) -> tuple[np.ndarray, int, bool]:
        """Refine q [36] toward targets tp [K,3] (weights wp [K]) and tr [R,3,3] (wr [R, 3], per world axis).

        Levenberg-Marquardt: a step that raises the cost is rejected and the damping grows
        tenfold; an accepted one shrinks it. Real mocap needs this: bare Gauss-Newton from a
        nearly straight knee (a singular leg) takes steps of radians, and a leg folds into the
        wrong branch (hip yaw at its limit) that warm starts then carry through the clip.
        """
        s = self.settings
        pin = self._pin
        nv = self.model.nv
        post = s.posture_weight ** 2
        pmask = self._pmask * wp[:, None, None]
        rmask = self._rmask * wr[:, :, None]   # [R, 3, nv]: each world axis of the error weighed
        q = q.copy()
        cost, b, Jp, Ja = self._cost(q, tp, wp, tr, wr)
        mu = s.damping
        for it in range(1, iters + 1):
            A = (Jp * pmask).reshape(-1, nv)
            if len(rmask):
                A = np.concatenate([A, (Ja[None] * rmask).reshape(-1, nv)], axis=0)
            H0 = A.T @ A + self._post_diag
            g = A.T @ b
            g[6:] += post * (self.q_posture[7:] - q[7:])
            dq = self._solve_free(H0, g, mu, None)
            # Active set: a joint at a limit is held there only while the step pushes it outward.
            held = ((q[7:] <= self.lower) & (dq[6:] < 0)) | ((q[7:] >= self.upper) & (dq[6:] > 0))
            if held.any():
                free = np.ones(nv, dtype=bool)
                for _ in range(3):
                    free[6:] &= ~held
                    dq = self._solve_free(H0, g, mu, free)
                    held = free[6:] & (((q[7:] <= self.lower) & (dq[6:] < 0)) | ((q[7:] >= self.upper) & (dq[6:] > 0)))
                    if not held.any():
                        break
            # Trust region: no coordinate moves more than max_step in one iteration.
            big = float(np.abs(dq).max())
            if big > s.max_step:
                dq *= s.max_step / big
            q_new = pin.integrate(self.model, q, dq)
            q_new[7:] = np.clip(q_new[7:], self.lower, self.upper)
            step = max(float(np.abs(dq[:6]).max()), float(np.abs(q_new[7:] - q[7:]).max()))
            if step < s.tol:  # converged; a step this small cannot raise the cost materially
                return q_new, it, True
            c_new, b_new, Jp_new, Ja_new = self._cost(q_new, tp, wp, tr, wr)
            if c_new <= cost:
                # Also converged when the cost stalls: a step along a near-null direction (wrist
                # roll under a hand point on its axis) keeps moving without improving anything.
                stalled = cost - c_new <= max(s.cost_rtol * cost, s.cost_atol)
                q, cost, b, Jp, Ja = q_new, c_new, b_new, Jp_new, Ja_new
                mu = max(s.damping, mu * 0.3)
                if stalled:
                    return q, it, True
            else:
                mu *= 10.0
        return q, iters, False

    def _solve_free(self, H0: np.ndarray, g: np.ndarray, mu: float, free: np.ndarray | None) -> np.ndarray:
        """Damped Newton step on the free dofs only (held dofs get zero; None: all free)."""
        H = H0 + mu * self._eye
        gf = g
        if free is not None:
            H = H[np.ix_(free, free)]
            gf = g[free]
        _, x, info = self._dposv(H, gf)
        if info != 0:  # not positive definite (cannot happen with damping > 0); fall back
            x = np.linalg.lstsq(H, gf, rcond=None)[0]
        if free is None:
            return x
        dq = np.zeros_like(g)
        dq[free] = x
        return dq

    def solve(self, tp: np.ndarray, wp: np.ndarray, tr: np.ndarray, wr: np.ndarray, q_init: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Whole clip: tp [T,K,3], wp [T,K], tr [T,R,3,3], wr [T,R] or [T,R,3] -> q [T,36], iterations [T],
        converged [T]. Orientation weights per world axis (x, y, z) let a task leave the yaw free."""
        wr = np.asarray(wr, dtype=np.float64)
        if wr.ndim == 2:
            wr = np.repeat(wr[:, :, None], 3, axis=2)
        T = tp.shape[0]
        Q = np.zeros((T, self.model.nq))
        iters = np.zeros(T, dtype=np.int32)
        conv = np.zeros(T, dtype=bool)
        q = np.asarray(q_init, dtype=np.float64)
        s = self.settings
        pin = self._pin
        for t in range(T):
            if t >= 2:  # warm start: previous solution, advanced at its last velocity
                q = pin.integrate(self.model, Q[t - 1], pin.difference(self.model, Q[t - 2], Q[t - 1]))
                q[7:] = np.clip(q[7:], self.lower, self.upper)
            q, iters[t], conv[t] = self.solve_frame(q, tp[t], wp[t], tr[t], wr[t],
                                                    s.first_frame_iters if t == 0 else s.max_iters)
            Q[t] = q
        return Q, iters, conv
