"""MuJoCo-Warp backend (the ``[gpu]`` extra): thousands of envs on a GPU, same MjModel.

Imported only when ``backend: warp`` is asked for; ``mujoco_warp`` and ``warp`` come from
``pip install '.[gpu]'``. State and derived fields are zero-copy torch views of the warp arrays
(``wp.to_torch``); per-env model fields are made by replacing a shared ``[1, ...]`` model array
with an ``[N, ...]`` copy, as mjlab's expand_model_fields does (with the constants ``set_const``
derives from them, else every env would write its constants into the one shared row).

On CUDA the decimation loop (ctrl schedule, physics steps, kinematics and camera poses) is one
captured CUDA graph, replayed each control step; on the CPU device it runs eagerly. The step makes
no host copy and no host sync: failures and buffer overflows are tracked on the device, and the
overflow check (a host read) runs every ``check_every`` steps (every step on the CPU device).
"""

from __future__ import annotations

import math

import mujoco
import torch

from shared.sim.backend import DERIVED_FIELDS, MODEL_FIELDS, STATE_FIELDS, PhysicsBackend
from shared.sim.device import warp_device_name

try:  # optional dependency: a clear error when missing, and importability checks in tests
    import mujoco_warp as mjw
    import warp as wp

    from shared.sim import warp_runtime
except ImportError as exc:  # pragma: no cover - exercised where the extra is missing
    mjw = None
    wp = None
    _IMPORT_ERROR: ImportError | None = exc
else:
    _IMPORT_ERROR = None

_CONST_INPUTS = ("body_mass", "body_ipos")
"""Model fields set_const reads (a change needs the derived constants below recomputed)."""
_CONST_OUTPUTS = ("body_subtreemass", "body_invweight0", "dof_invweight0", "actuator_acc0", "cam_pos0",
                  "cam_poscom0", "cam_mat0")
"""Batched model fields set_const writes from body masses and COMs (tendons, lights: the G1 has none)."""
_CONTACTS_PER_GEOM = {mujoco.mjtGeom.mjGEOM_SPHERE: 2, mujoco.mjtGeom.mjGEOM_CAPSULE: 4,
                      mujoco.mjtGeom.mjGEOM_BOX: 8}
"""Contacts one robot geom makes with the triangulated terrain at most in practice (a sphere: one per
triangle it straddles; a capsule: both caps; a box: its corners)."""
_SAFETY = 2
"""Headroom factor of the default buffer sizes over that estimate."""


def available() -> bool:
    """Whether mujoco_warp and warp import."""
    return mjw is not None


class BufferOverflow(RuntimeError):
    """A MuJoCo-Warp contact or constraint buffer was too small: the step dropped contacts or constraints."""


def buffer_sizes(model: mujoco.MjModel) -> tuple[int, int]:
    """Default (nconmax, njmax) per env from the model: the contacts its colliding geoms can make with the
    ground (the terrain heightfield, or planes), their constraint rows, joint limits and friction loss."""
    ground = [i for i in range(model.ngeom) if model.geom_bodyid[i] == 0 and model.geom_contype[i]]
    robot = [i for i in range(model.ngeom) if model.geom_bodyid[i] > 0 and model.geom_conaffinity[i]]
    ncon = sum(_CONTACTS_PER_GEOM.get(mujoco.mjtGeom(model.geom_type[i]), 8) for i in robot) * max(len(ground), 1)
    elliptic = model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    rows_per_contact = max(int(model.geom_condim[i]) if elliptic else max(2 * (int(model.geom_condim[i]) - 1), 1)
                           for i in range(model.ngeom))
    nlimit = int(model.jnt_limited.sum()) + int((model.dof_frictionloss > 0).sum()) + model.neq * 6
    nconmax = _SAFETY * ncon
    njmax = nconmax * rows_per_contact + nlimit
    return nconmax, 8 * math.ceil(njmax / 8)


class WarpBackend(PhysicsBackend):
    """N worlds of one model in MuJoCo-Warp."""

    def __init__(self, model: mujoco.MjModel, num_envs: int, device: str | torch.device = "cuda",
                 nconmax: int | None = None, njmax: int | None = None, check_every: int | None = None,
                 graph: bool | None = None):
        if mjw is None:
            raise ImportError("backend 'warp' needs the [gpu] extra: pip install '.[gpu]' "
                              f"(mujoco_warp / warp failed to import: {_IMPORT_ERROR})")
        warp_runtime.init()
        self.model = model
        self.num_envs = num_envs
        self.device = torch.device(device)
        self.wp_device = warp_device_name(self.device)
        """Warp's name of the device: the torch device's own index (cuda:LOCAL_RANK under torchrun)."""
        cuda = self.device.type == "cuda"
        default_con, default_j = buffer_sizes(model)
        self.nconmax = nconmax or default_con
        """Contacts per env (MuJoCo-Warp pools nconmax * N over all envs)."""
        self.njmax = njmax or default_j
        """Constraint rows per env."""
        self.check_every = check_every or (100 if cuda else 1)
        """Steps between overflow checks (the check reads the device: a host sync on CUDA)."""
        self.use_graph = cuda if graph is None else graph
        """Replay the decimation loop as a captured CUDA graph."""
        with wp.ScopedDevice(self.wp_device):
            self.m = mjw.put_model(model)
            """The device model."""
            # buffers are reported by the overflow check; MuJoCo-Warp's own per-kernel prints would repeat it
            self.m.opt.warn_overflow = 0
            self.d = mjw.make_data(model, nworld=num_envs, nconmax=self.nconmax, njmax=self.njmax)
            """The device data, nworld = num_envs."""
        self._state = {k: wp.to_torch(getattr(self.d, k)) for k in STATE_FIELDS}
        self._derived = {k: self._view(getattr(self.d, k)) for k in DERIVED_FIELDS}
        self._model: dict[str, torch.Tensor] = {}
        self._overflow = wp.to_torch(self.d.overflow)
        self._nefc, self._nacon, self._ncollision = (wp.to_torch(a) for a in (self.d.nefc, self.d.nacon,
                                                                               self.d.ncollision))
        self._seen = torch.zeros(num_envs, dtype=self._overflow.dtype, device=self.device)
        """[N] overflow bits (mujoco_warp.OverflowType) raised since the last check."""
        self._peak = torch.zeros(3, dtype=torch.long, device=self.device)
        """Largest (nefc of one env, contacts of all envs, broadphase pairs of all envs) since construction."""
        self._steps = 0
        self._sched: torch.Tensor | None = None
        self._graphs: dict[tuple[int, bool], object] = {}
        self._key_qpos = torch.as_tensor(model.key_qpos[0] if model.nkey else model.qpos0,
                                         dtype=self._state["qpos"].dtype, device=self.device)
        self._key_ctrl = torch.as_tensor(model.key_ctrl[0] if model.nkey else [0.0] * model.nu,
                                         dtype=self._state["ctrl"].dtype, device=self.device)
        self._mask = torch.zeros(num_envs, dtype=torch.bool, device=self.device)
        self.reset(torch.arange(num_envs, device=self.device))
        self.forward(torch.arange(num_envs, device=self.device))

    def _view(self, arr) -> torch.Tensor:
        t = wp.to_torch(arr)
        return t.reshape(t.shape[0], t.shape[1], -1) if t.dim() == 4 else t  # mat33 -> [N, n, 9]

    def _stream(self):
        return warp_runtime.torch_stream(self.device)

    def state(self, name: str) -> torch.Tensor:
        return self._state[name]

    def derived(self, name: str) -> torch.Tensor:
        return self._derived[name]

    def _expand(self, name: str) -> torch.Tensor:
        """Give model field ``name`` one row per env (a copy of the shared row); its live torch view."""
        shared = getattr(self.m, name)
        with wp.ScopedDevice(self.wp_device):
            per_env = wp.empty((self.num_envs, *shared.shape[1:]), dtype=shared.dtype)
        view = self._view(per_env)
        view.copy_(self._view(shared).expand_as(view))
        setattr(self.m, name, per_env)
        self._graphs.clear()  # captured graphs hold the old array
        return view

    def model_field(self, name: str) -> torch.Tensor:
        if name not in MODEL_FIELDS:
            raise KeyError(f"model field {name!r} is not randomised by the env (known: {MODEL_FIELDS})")
        if name not in self._model:
            self._model[name] = self._expand(name)
            if name in _CONST_INPUTS:
                for out in _CONST_OUTPUTS:
                    if out not in self._model and getattr(self.m, out).shape[0] == 1:
                        self._model[out] = self._expand(out)
        return self._model[name]

    def model_changed(self, ids: torch.Tensor) -> None:
        if len(ids) and any(k in self._model for k in _CONST_INPUTS):
            with self._stream():
                # all envs at once (MuJoCo-Warp has no per-world set_const); the others recompute the same values
                mjw.set_const(self.m, self.d)

    def _physics(self, nstep: int, sched) -> None:
        """The decimation loop: the captured graph's body."""
        for k in range(nstep):
            if sched is not None:
                wp.copy(self.d.ctrl, sched[k])
            mjw.step(self.m, self.d)
        mjw.kinematics(self.m, self.d)  # positions and camera poses at the new state, as the CPU backend
        mjw.camlight(self.m, self.d)

    def step(self, nstep: int, ctrl_schedule: torch.Tensor | None = None) -> torch.Tensor:
        sched = None
        if ctrl_schedule is not None:
            if self._sched is None or self._sched.shape[0] != nstep:
                self._sched = torch.empty(nstep, self.num_envs, self.model.nu, dtype=self._state["ctrl"].dtype,
                                          device=self.device)
                self._graphs.clear()
            self._sched.copy_(ctrl_schedule)
            sched = wp.from_torch(self._sched)
        if self.use_graph:
            self._replay(nstep, sched)
        else:
            with self._stream():
                self._physics(nstep, sched)
        self._track()
        self._steps += 1
        if self._steps % self.check_every == 0:
            self.check_overflow()
        qpos, qvel = self._state["qpos"], self._state["qvel"]
        return ~(torch.isfinite(qpos).all(-1) & torch.isfinite(qvel).all(-1))

    def _replay(self, nstep: int, sched) -> None:
        """Launch the decimation loop's CUDA graph (captured on first use) on warp's stream, ordered after
        torch's pending work and before torch's next (stream waits on the device, no host sync)."""
        key = (nstep, sched is not None)
        torch_stream = warp_runtime.warp_stream(self.device)
        stream = wp.get_stream(self.wp_device)
        if key not in self._graphs:
            with wp.ScopedDevice(self.wp_device):
                stream.wait_stream(torch_stream)
                self._physics(nstep, sched)  # loads every kernel module before the capture
                with wp.ScopedCapture(device=self.wp_device, stream=stream) as capture:
                    self._physics(nstep, sched)
                torch_stream.wait_stream(stream)
            self._graphs[key] = capture.graph
            return  # the warm-up step above was this call's step; the capture only recorded
        stream.wait_stream(torch_stream)
        wp.capture_launch(self._graphs[key], stream=stream)
        torch_stream.wait_stream(stream)

    def _track(self) -> None:
        """Fold this step's overflow bits and buffer peaks into the running record (device ops only)."""
        self._seen |= self._overflow
        used = torch.stack([self._nefc.max(), self._nacon[0], self._ncollision[0]]).long()
        torch.maximum(self._peak, used, out=self._peak)

    def peaks(self) -> dict[str, int]:
        """The largest buffer use since construction (reads the device), beside the sizes: for tuning them."""
        nefc, con, pairs = (int(x) for x in self._peak.tolist())
        return {"nefc_per_env": nefc, "njmax": self.njmax, "contacts_all_envs": con, "broadphase_pairs": pairs,
                "naconmax": self.nconmax * self.num_envs}

    def check_overflow(self) -> None:
        """Raise ``BufferOverflow`` naming the buffer and the size to set if any step since the last check
        dropped contacts or constraints (reads the device)."""
        seen = self._seen.clone()
        self._seen.zero_()
        bits = 0
        for b in (seen.unique().tolist() if bool(seen.any()) else []):
            bits |= int(b)
        if not bits:
            return
        peak_nefc, peak_con, peak_pairs = (int(x) for x in self._peak.tolist())
        n, msgs = self.num_envs, []
        if bits & mjw.OverflowType.NEFC:
            msgs.append(f"njmax={self.njmax} constraint rows per env, but an env needed {peak_nefc}: "
                        f"set env.warp_njmax >= {8 * math.ceil(peak_nefc * 1.25 / 8)}")
        if bits & (mjw.OverflowType.NARROWPHASE | mjw.OverflowType.BROADPHASE):
            need = max(peak_con, peak_pairs if bits & mjw.OverflowType.BROADPHASE else 0)
            msgs.append(f"nconmax={self.nconmax} contacts per env ({self.nconmax * n} over {n} envs), but the "
                        f"envs made {need}: set env.warp_nconmax >= {math.ceil(need * 1.25 / n)}")
        other = bits & ~int(mjw.OverflowType.NEFC | mjw.OverflowType.NARROWPHASE | mjw.OverflowType.BROADPHASE)
        if other:
            msgs.append(f"other MuJoCo-Warp overflows: {mjw.OverflowType(other)!r}")
        raise BufferOverflow("MuJoCo-Warp buffer overflow (contacts or constraints were dropped): " + "; ".join(msgs))

    def reset(self, ids: torch.Tensor) -> None:
        if not len(ids):
            return
        self._seen |= self._overflow  # reset_data clears the bits of the worlds it resets
        self._mask.zero_()
        self._mask[ids] = True
        with self._stream():
            mjw.reset_data(self.m, self.d, reset=wp.from_torch(self._mask))
        self._state["qpos"][ids] = self._key_qpos
        self._state["ctrl"][ids] = self._key_ctrl

    def forward(self, ids: torch.Tensor) -> None:
        if len(ids):
            with self._stream():
                mjw.forward(self.m, self.d)  # every world (no per-world forward): the others recompute the same state
