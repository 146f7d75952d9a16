"""The physics backend interface: N copies of one MjModel stepped in one batched call.

The env reads and writes simulation state only through this interface, as torch tensors
of shape ``[N, ...]`` that stay live across steps (views, where the backend allows), so the
hot path has no per-env Python loop. ``backend_cpu`` runs mujoco.batch.Batch (MuJoCo 4, C
threads, GIL released); ``backend_warp`` runs MuJoCo-Warp on a GPU (or slowly on the CPU).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import mujoco
import torch

STATE_FIELDS = ("qpos", "qvel", "ctrl", "xfrc_applied")
"""State the env writes: live, writable ``[N, ...]`` tensors (``xfrc_applied`` [N, nbody, 6]: world force,
torque on each body, as set before a step)."""
DERIVED_FIELDS = ("xpos", "xquat", "cfrc_ext", "actuator_force", "qacc", "cam_xpos", "cam_xmat", "site_xpos",
                  "sensordata")
"""Derived fields the env reads after a step: ``[N, ...]`` tensors refreshed by every call."""
MODEL_FIELDS = ("geom_friction", "body_mass", "body_ipos", "actuator_gainprm", "actuator_biasprm")
"""Model fields the env randomises per env."""


class PhysicsBackend(ABC):
    """N simulations of one model, with batched state access."""

    model: mujoco.MjModel
    """The host model every simulation is a copy of."""
    num_envs: int
    """Number of simulations."""
    device: torch.device
    """Where the state tensors live."""

    @abstractmethod
    def state(self, name: str) -> torch.Tensor:
        """Live, writable ``[N, ...]`` tensor of a state field in STATE_FIELDS (float64 on CPU)."""

    @abstractmethod
    def derived(self, name: str) -> torch.Tensor:
        """``[N, ...]`` tensor of a derived field in DERIVED_FIELDS, current after ``step``/``forward``."""

    @abstractmethod
    def model_field(self, name: str) -> torch.Tensor:
        """Live, writable ``[N, ...]`` per-env copy of a model field in MODEL_FIELDS."""

    @abstractmethod
    def model_changed(self, ids: torch.Tensor) -> None:
        """Recompute constants derived from edited model fields (masses, COM) for envs ``ids``."""

    @abstractmethod
    def step(self, nstep: int, ctrl_schedule: torch.Tensor | None = None) -> torch.Tensor:
        """Advance every env by ``nstep`` physics steps; return ``[N]`` bool: the envs that failed.

        ``ctrl_schedule`` ``[nstep, N, nu]`` sets ctrl before each physics step (actuator delay);
        None keeps the current ctrl. A failed env (NaN, MuJoCo error, instability warning) has
        undefined state and must be reset by the caller; the others advanced normally.
        Positions and velocities of the derived fields are current at the new state.
        """

    supports_engine_delay: bool = False
    """Whether ``set_actuator_delay`` works: the model's actuators keep a ctrl history (``nsample``)."""

    def set_actuator_delay(self, ids: torch.Tensor, steps: torch.Tensor) -> None:
        """Delay the ctrl of envs ``ids`` by ``steps`` [len(ids)] physics steps inside the engine."""
        raise RuntimeError(f"{type(self).__name__} has no engine-side actuator delay; use a ctrl schedule")

    def hold_ctrl_history(self, ids: torch.Tensor) -> None:
        """Fill the ctrl history of envs ``ids`` with their current ctrl (after a reset: no stale targets)."""
        raise RuntimeError(f"{type(self).__name__} has no engine-side actuator delay; use a ctrl schedule")

    @abstractmethod
    def reset(self, ids: torch.Tensor) -> None:
        """Reset envs ``ids`` to the model's defaults (the caller then writes state and calls forward)."""

    @abstractmethod
    def forward(self, ids: torch.Tensor) -> None:
        """Recompute the derived fields of envs ``ids`` from their state."""


def add_ctrl_history(spec: mujoco.MjSpec, nsample: int) -> None:
    """Give every actuator a zero-order-hold history of its last ``nsample`` ctrl samples (MuJoCo's
    actuator delay: the force uses the sample ``actuator_delay`` seconds old)."""
    for a in spec.actuators:
        a.nsample = nsample
        a.interp = 0  # zero-order hold: a delayed target applies unchanged, as the robot's PD sees it


def add_contact_force_sensor(spec: mujoco.MjSpec, site: str) -> None:
    """Add an accelerometer on ``site``: MuJoCo then runs mj_rnePostConstraint every step,
    which fills ``cfrc_ext`` (per-body contact wrench) that contact rewards and terminations read."""
    spec.add_sensor(name="contact_force_trigger", type=mujoco.mjtSensor.mjSENS_ACCELEROMETER,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname=site)


def make_backend(kind: str, model: mujoco.MjModel, num_envs: int, *, nthread: int = 0,
                 device: str | torch.device = "cpu", persistent: bool = True, nconmax: int = 0,
                 njmax: int = 0) -> PhysicsBackend:
    """Backend ``kind`` ("cpu" or "warp") for ``num_envs`` copies of ``model`` (``persistent``: CPU only;
    ``nconmax``/``njmax``: MuJoCo-Warp's buffers, 0 = sized from the model)."""
    if kind == "cpu":
        from shared.sim.backend_cpu import CpuBackend

        return CpuBackend(model, num_envs, nthread=nthread, persistent=persistent)
    if kind == "warp":
        from shared.sim.backend_warp import WarpBackend

        return WarpBackend(model, num_envs, device=device, nconmax=nconmax or None, njmax=njmax or None)
    raise ValueError(f"backend: expected 'cpu' or 'warp', got {kind!r}")
