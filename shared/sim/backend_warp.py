"""MuJoCo-Warp backend (the ``[gpu]`` extra): thousands of envs on a GPU, same MjModel.

Imported only when ``backend: warp`` is asked for; ``mujoco_warp`` and ``warp`` come from
``pip install -e '.[gpu]'``. State and derived fields are zero-copy torch views of the
warp arrays (``wp.to_torch``); per-env model fields are made by replacing a shared
``[1, ...]`` model array with an ``[N, ...]`` copy, as mjlab's expand_model_fields does.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch

from shared.sim.backend import DERIVED_FIELDS, MODEL_FIELDS, STATE_FIELDS, PhysicsBackend

try:  # optional dependency: a clear error when missing, and importability checks in tests
    import mujoco_warp as mjw
    import warp as wp
except ImportError as exc:  # pragma: no cover - exercised where the extra is missing
    mjw = None
    wp = None
    _IMPORT_ERROR: ImportError | None = exc
else:
    _IMPORT_ERROR = None


def available() -> bool:
    """Whether mujoco_warp and warp import."""
    return mjw is not None


class WarpBackend(PhysicsBackend):
    """N worlds of one model in MuJoCo-Warp."""

    def __init__(self, model: mujoco.MjModel, num_envs: int, device: str | torch.device = "cuda",
                 nconmax: int = 64, njmax: int = 256):
        if mjw is None:
            raise ImportError("backend 'warp' needs the [gpu] extra: pip install -e '.[gpu]' "
                              f"(mujoco_warp / warp failed to import: {_IMPORT_ERROR})")
        self.model = model
        self.num_envs = num_envs
        self.device = torch.device(device)
        wp.init()
        self._wp_device = "cuda:0" if self.device.type == "cuda" else "cpu"
        with wp.ScopedDevice(self._wp_device):
            self.m = mjw.put_model(model)
            """The device model."""
            self.d = mjw.make_data(model, nworld=num_envs, nconmax=nconmax, njmax=njmax)
            """The device data, nworld = num_envs."""
        self._state = {k: wp.to_torch(getattr(self.d, k)) for k in STATE_FIELDS}
        self._derived = {k: self._view(getattr(self.d, k)) for k in DERIVED_FIELDS}
        self._model: dict[str, torch.Tensor] = {}
        self.reset(torch.arange(num_envs, device=self.device))
        self.forward(torch.arange(num_envs, device=self.device))

    def _view(self, arr) -> torch.Tensor:
        t = wp.to_torch(arr)
        return t.reshape(t.shape[0], t.shape[1], -1) if t.dim() == 4 else t  # mat33 -> [N, n, 9]

    def state(self, name: str) -> torch.Tensor:
        return self._state[name]

    def derived(self, name: str) -> torch.Tensor:
        return self._derived[name]

    def model_field(self, name: str) -> torch.Tensor:
        if name not in MODEL_FIELDS:
            raise KeyError(f"model field {name!r} is not randomised by the env (known: {MODEL_FIELDS})")
        if name not in self._model:
            shared = getattr(self.m, name)
            host = np.asarray(getattr(self.model, name))
            tiled = np.ascontiguousarray(np.broadcast_to(host, (self.num_envs, *host.shape)))
            with wp.ScopedDevice(self._wp_device):
                per_env = wp.array(tiled, dtype=shared.dtype)
            setattr(self.m, name, per_env)
            self._model[name] = self._view(per_env)
        return self._model[name]

    def model_changed(self, ids: torch.Tensor) -> None:
        if len(ids) and any(k in self._model for k in ("body_mass", "body_ipos")):
            mjw.set_const(self.m, self.d)

    def step(self, nstep: int, ctrl_schedule: torch.Tensor | None = None) -> torch.Tensor:
        ctrl = self._state["ctrl"]
        for k in range(nstep):
            if ctrl_schedule is not None:
                ctrl.copy_(ctrl_schedule[k])
            mjw.step(self.m, self.d)
        mjw.kinematics(self.m, self.d)  # positions current at the new state, as the CPU backend
        qpos, qvel = self._state["qpos"], self._state["qvel"]
        return ~(torch.isfinite(qpos).all(-1) & torch.isfinite(qvel).all(-1))

    def reset(self, ids: torch.Tensor) -> None:
        if not len(ids):
            return
        mask = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        mask[ids] = True
        mjw.reset_data(self.m, self.d, reset=wp.from_torch(mask))
        if self.model.nkey:
            key_qpos = torch.as_tensor(self.model.key_qpos[0], dtype=self._state["qpos"].dtype, device=self.device)
            key_ctrl = torch.as_tensor(self.model.key_ctrl[0], dtype=self._state["ctrl"].dtype, device=self.device)
            self._state["qpos"][ids] = key_qpos
            self._state["ctrl"][ids] = key_ctrl

    def forward(self, ids: torch.Tensor) -> None:
        if len(ids):
            mjw.forward(self.m, self.d)
