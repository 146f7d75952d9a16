"""CPU backend: ``mujoco.batch.Batch`` (MuJoCo 4), all envs in one multi-threaded C call."""

from __future__ import annotations

import functools
import warnings

import mujoco
import numpy as np
import torch
from mujoco.batch import Batch, SimulationError

from shared.sim.backend import DERIVED_FIELDS, MODEL_FIELDS, STATE_FIELDS, PhysicsBackend

_MODEL_CONST_FIELDS = ("body_mass", "body_ipos")  # read by mj_setConst


class CpuBackend(PhysicsBackend):
    """N simulations in one ``Batch``; tensors are zero-copy views of the batch's arrays."""

    def __init__(self, model: mujoco.MjModel, num_envs: int, nthread: int = 0, persistent: bool = True):
        self.model = model
        self.num_envs = num_envs
        self.device = torch.device("cpu")
        # persistent: one MjData per env, so a step continues from the stages the last call computed
        # (EnvConfig.persistent_physics)
        self.batch = Batch(model, num_envs, nthread=nthread, persistent=persistent)
        """The MuJoCo batch (nsim = num_envs)."""
        self._state = {k: torch.from_numpy(self.batch.bind(k)) for k in STATE_FIELDS}
        with warnings.catch_warnings():  # outputs are read-only views; the env never writes them
            warnings.simplefilter("ignore", UserWarning)
            self._derived = {k: torch.from_numpy(self.batch.bind(k)) for k in DERIVED_FIELDS}
        self._model: dict[str, torch.Tensor] = {}
        self._warnings = self._warning_count()
        self.batch.reset(keyframe=0 if model.nkey else -1)

    def _warning_count(self) -> np.ndarray:
        """[N] total MuJoCo warnings (bad qpos/qvel/qacc, ...) each env has raised so far."""
        return self.batch.warning[..., 1].sum(axis=-1).copy()

    def state(self, name: str) -> torch.Tensor:
        return self._state[name]

    def derived(self, name: str) -> torch.Tensor:
        return self._derived[name]

    def model_field(self, name: str) -> torch.Tensor:
        if name not in MODEL_FIELDS:
            raise KeyError(f"model field {name!r} is not randomised by the env (known: {MODEL_FIELDS})")
        if name not in self._model:
            self._model[name] = torch.from_numpy(self.batch.expand(name))
        return self._model[name]

    def model_changed(self, ids: torch.Tensor) -> None:
        if any(k in self._model for k in _MODEL_CONST_FIELDS) and len(ids):
            self.batch.set_const(np.sort(ids.cpu().numpy()).astype(np.int32))

    def _call(self, fn, ids: np.ndarray | None = None, **kw) -> np.ndarray:
        """Run a batch call; return [N] bool of envs that raised (they kept their pre-call state)."""
        failed = np.zeros(self.num_envs, dtype=bool)
        try:
            fn(ids=ids, **kw)
        except SimulationError as exc:
            failed[exc.ids] = True
        return failed

    def step(self, nstep: int, ctrl_schedule: torch.Tensor | None = None) -> torch.Tensor:
        vel = int(mujoco.mjtStage.mjSTAGE_VEL)
        if ctrl_schedule is None:
            failed = self._call(self.batch.step, nstep=nstep, stage=vel)
        else:
            failed = np.zeros(self.num_envs, dtype=bool)
            ctrl = self._state["ctrl"]
            for k in range(nstep):
                ctrl.copy_(ctrl_schedule[k])
                failed |= self._call(self.batch.step, nstep=1, stage=vel if k == nstep - 1 else 0)
        count = self._warning_count()
        # MuJoCo resets a diverged simulation itself and counts a warning: report it as failed
        failed |= count > self._warnings
        self._warnings = count
        return torch.from_numpy(failed)

    @property
    def supports_engine_delay(self) -> bool:
        return bool(self.model.nhistory) and bool((self.model.actuator_history[:, 0] > 0).all())

    def set_actuator_delay(self, ids: torch.Tensor, steps: torch.Tensor) -> None:
        if not self.supports_engine_delay:
            super().set_actuator_delay(ids, steps)
        if len(ids):
            # (d - 0.5) steps, not d: the zero-order hold then reads the sample d steps old with half
            # a step of margin against the round-off of the accumulated sim time; 0 = the current ctrl
            d = steps.cpu().numpy().astype(np.float64)
            delay = np.where(d > 0, (d - 0.5) * self.model.opt.timestep, 0.0)
            self.batch.expand("actuator_delay")[ids.cpu().numpy()] = delay[:, None]

    def hold_ctrl_history(self, ids: torch.Tensor) -> None:
        if not self.supports_engine_delay:
            super().hold_ctrl_history(ids)
        if len(ids):
            idx = ids.cpu().numpy()[:, None]
            slots, owner = self._history_slots
            self.batch.bind("history")[idx, slots] = self.batch.bind("ctrl")[idx, owner]

    @functools.cached_property
    def _history_slots(self) -> tuple[np.ndarray, np.ndarray]:
        """([1, K] history slots of the ctrl values, [1, K] the actuator of each): per actuator the
        history is [2 bookkeeping slots, nsample times, nsample values]."""
        m = self.model
        slots = [np.arange(adr + 2 + ns, adr + 2 + 2 * ns)
                 for adr, ns in zip(m.actuator_historyadr, m.actuator_history[:, 0], strict=True)]
        owner = [np.full(len(s), a) for a, s in enumerate(slots)]
        return np.concatenate(slots)[None], np.concatenate(owner)[None]

    def raw_twin(self) -> Batch:
        """A plain ``Batch`` (shared MjData, no bound fields) of the same model, env count and threads:
        the raw-physics yardstick of the benchmarks. ``sync_twin`` copies this backend's state into it."""
        return Batch(self.model, self.num_envs, nthread=self.batch.nthread)

    def sync_twin(self, twin: Batch) -> None:
        """Give ``twin`` this backend's state (the same contacts, so the same physics cost)."""
        for k in STATE_FIELDS:
            twin.bind(k)[:] = self.batch.bind(k)

    def reset(self, ids: torch.Tensor) -> None:
        if len(ids):
            idx = np.sort(ids.cpu().numpy()).astype(np.int32)
            self.batch.reset(idx, keyframe=0 if self.model.nkey else -1, stage=int(mujoco.mjtStage.mjSTAGE_NONE))
            self._warnings[idx] = self._warning_count()[idx]

    def forward(self, ids: torch.Tensor) -> None:
        if len(ids):
            idx = np.sort(ids.cpu().numpy()).astype(np.int32)
            self._call(self.batch.forward, idx, stage=int(mujoco.mjtStage.mjSTAGE_VEL))
