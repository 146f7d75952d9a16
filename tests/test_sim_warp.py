"""The MuJoCo-Warp path (the ``[gpu]`` extra), run on warp's CPU device: backend parity with the CPU
backend on a baked terrain, depth kernels vs numba, the buffer-overflow guard, the host-transfer audit
of the step, and the device each torchrun rank takes.

One module-scoped pair of 4-env envs carries the parity tests: the first MuJoCo-Warp construction
compiles its kernels (~40 s on 2 cores, cached afterwards in ``warp_runtime.cache_dir()``).
``WARP_TEST_DEVICE=cuda`` runs the backend-level parity on a GPU as well (the CUDA-graph step, torch's
stream; ``benchmarks/gpu_session.sh`` does); the env-level tests stay on the CPU device, where torch's
random draws are the CPU backend's.
"""

from __future__ import annotations

import copy
import math
import os

import mujoco
import numpy as np
import pytest
import torch
from smoke_terrain import bake_smoke_terrain

from shared.config import build
from shared.heightfield import Heightfield
from shared.sim import EnvConfig, ParkourEnv
from shared.sim.device import resolve_device, warp_device_name

torch.set_num_threads(1)

STEPS = 50
"""Control steps of the parity rollout (1 s at 50 Hz, 200 physics steps)."""
WARP_DEVICE = os.environ.get("WARP_TEST_DEVICE", "cpu")
"""Device of the backend-level parity test (warp's CPU device in ``make test``)."""
RESET_AT, RESET_IDS = 25, [1, 3]
"""Mid-rollout: envs 1 and 3 start new episodes (new spawn and new friction, mass, COM, gains draws)."""


def _warp_available() -> bool:
    from shared.sim import backend_warp

    return backend_warp.available()


needs_warp = pytest.mark.skipif(not _warp_available(), reason="mujoco_warp is not installed (the [gpu] extra)")


@pytest.mark.parametrize(("environ", "configured", "expected"), [
    ({}, "cpu", "cpu"),
    ({}, "cuda", "cuda:0"),
    ({"LOCAL_RANK": "3", "WORLD_SIZE": "4", "RANK": "7"}, "cuda", "cuda:3"),  # second node: local, not global rank
    ({"LOCAL_RANK": "1", "WORLD_SIZE": "2"}, "cpu", "cuda:1"),  # torchrun ranks always take their own GPU
    ({"LOCAL_RANK": "2", "WORLD_SIZE": "1"}, "cuda:0", "cuda:2"),
    ({"WORLD_SIZE": "1"}, "cuda:1", "cuda:1"),
])
def test_each_rank_takes_cuda_local_rank_for_torch_and_warp(environ, configured, expected) -> None:
    dev = resolve_device(configured, environ)
    assert str(dev) == expected
    assert warp_device_name(dev) == (expected if expected != "cpu" else "cpu")


@pytest.fixture(scope="module")
def terrain(tmp_path_factory) -> dict:
    """terrain_gen's smoke profile bake (2 rows x 9 types of 4 m tiles at 5 cm), heightfield and tiles."""
    return bake_smoke_terrain(tmp_path_factory.mktemp("terrain"))


def _env(backend: str, terrain: dict) -> ParkourEnv:
    # randomisation of every per-env model field on; noise models off so that both see the same inputs
    rand = {"friction": True, "base_mass": True, "base_com": True, "pd_gains": True, "joint_offsets": False,
            "pushes": False, "actuator_delay": True}
    cfg = {"num_envs": 4, "nthread": 1, "backend": backend, "seed": 3, "randomization": rand,
           "observations": {"noise": False}, "depth": {"noise": {"level": 0.0}},
           "terrain": terrain | {"spawn_xy_noise": 0.3}, "curriculum": {"max_init_level": 1},
           "commands": {"standing_fraction": 0.0}}
    return ParkourEnv(build(EnvConfig, cfg))


@pytest.fixture(scope="module")
def rollout(terrain) -> dict:
    """Both backends, same seed, same nonzero actions, STEPS control steps; per step what each read."""
    envs = {k: _env(k, terrain) for k in ("cpu", "warp")}
    rec: dict[str, dict[str, list]] = {k: {"qpos": [], "cam_pos": [], "cam_mat": [], "sensor": [], "depth": [],
                                          "dones": []} for k in envs}
    phase = torch.linspace(0, math.pi, 29)
    for t in range(STEPS):
        a = 0.4 * torch.sin(2 * math.pi * t / 25 + phase).expand(4, 29)
        for k, env in envs.items():
            if t == RESET_AT:
                with torch.inference_mode():
                    env._reset_envs(torch.tensor(RESET_IDS, device=env.device))
            obs, _, dones, _ = env.step(a.to(env.device))
            b, r = env.backend, rec[k]
            r["qpos"].append(b.state("qpos").double().cpu().clone())
            r["cam_pos"].append(b.derived("cam_xpos")[:, env.cam_id].double().cpu().clone())
            r["cam_mat"].append(b.derived("cam_xmat")[:, env.cam_id].double().cpu().clone())
            r["sensor"].append(b.derived("sensordata").double().cpu().clone())
            r["depth"].append(env.depth_camera.raw.cpu().clone())
            r["dones"].append(dones.cpu().clone())
    out = {k: {f: torch.stack(v) for f, v in r.items()} for k, r in rec.items()}
    out["envs"] = envs
    return out


@needs_warp
def test_warp_backend_tracks_the_cpu_backend_on_terrain(rollout) -> None:
    """Base pose, joints and camera pose agree over 50 control steps with contacts, actuator delay,
    per-env friction/mass/COM/gains and a mid-rollout reset of two envs.

    Tolerances: MuJoCo-Warp computes in float32, the CPU backend in float64, so the two drift apart
    where contacts amplify rounding (the spawn drop, each touchdown). Measured over this rollout: base
    height 0.65 mm, base xy 5.3 mm, joints 0.086 rad at worst (a landing transient; mean 1.3e-3 rad),
    camera position 6 mm, camera rotation 0.023; the bounds are ~3x that. For scale, the same rollout
    with a 10 % heavier pelvis on the warp side only is off by 3.8 mm in height and 17 mm at the camera
    (both caught); the derived constants barely move a 1 s trajectory (1.3 mm height without them), so
    the next test compares those with MuJoCo's directly.
    """
    cpu, gpu = rollout["cpu"], rollout["warp"]
    assert not cpu["dones"].any() and not gpu["dones"].any()  # nobody fell: the same 50 steps on both
    err = (cpu["qpos"] - gpu["qpos"]).abs()
    assert float(err[..., 2].max()) < 2e-3, f"base height error {float(err[..., 2].max()):.2e} m"
    assert float(err[..., :2].max()) < 1.5e-2, f"base xy error {float(err[..., :2].max()):.2e} m"
    assert float(err[..., 7:].max()) < 0.25 and float(err[..., 7:].mean()) < 5e-3
    assert float((cpu["cam_pos"] - gpu["cam_pos"]).abs().max()) < 1.5e-2
    assert float((cpu["cam_mat"] - gpu["cam_mat"]).abs().max()) < 0.06
    # right after the reset both backends start the two new episodes from the same state
    torch.testing.assert_close(gpu["qpos"][RESET_AT, RESET_IDS], cpu["qpos"][RESET_AT, RESET_IDS], atol=1e-5, rtol=0)
    # the robots moved: the parity is over a real motion, not a stand-still
    assert float((cpu["qpos"][-1, :, 7:] - cpu["qpos"][0, :, 7:]).abs().max()) > 0.1


@needs_warp
def test_warp_sensor_data_and_depth_follow_the_cpu_backend(rollout) -> None:
    """The accelerometer (the model's one sensor) and the ray-cast depth (device kernels on the warp
    env, numba on the CPU env) from the two backends' camera poses.

    Tolerances: the accelerometer reads contact impulses, which float32 vs float64 changes step to step;
    its mean over the rollout agrees within 1.2 % (measured), bound 5 %. Depth follows the camera pose,
    which differs by mm (above), and at grazing angles a mm of pose is cm of depth: measured median
    1.2 mm, 99.4 % of pixels within 5 cm; bounds 5 mm and 98 %.
    """
    cpu, gpu = rollout["cpu"], rollout["warp"]
    acc_c, acc_g = cpu["sensor"].mean(0), gpu["sensor"].mean(0)
    assert float((acc_c - acc_g).norm(dim=-1).max()) < 0.05 * float(acc_c.norm(dim=-1).min())
    d = (cpu["depth"] - gpu["depth"]).abs()
    assert float(d.median()) < 5e-3 and float((d < 0.05).float().mean()) > 0.98
    assert float((cpu["depth"] < 2.5).float().mean()) > 0.3  # the terrain is in view


@needs_warp
def test_backend_step_with_delay_schedule_and_mass_change_matches_cpu() -> None:
    """Backend to backend, no env: two G1s on flat ground at the origin, 50 control steps of a per-physics-
    step ctrl schedule (the actuator-delay path, captured in the CUDA graph on a GPU) after a 3 kg heavier
    pelvis and a 2.5 cm torso COM shift in env 1 only.

    Tolerance: at the origin and standing, float32 vs float64 stays at ~1e-6 m (measured); 1e-4 m is far
    below what a wrong mass, COM or constant would do (mm within a second), and below the env-level
    bounds, which include the far-from-origin float32 rounding of the terrain tiles (x ~ -16 m).
    """
    from shared.g1 import DEFAULT_JOINT_POS, build_mujoco_model
    from shared.sim.backend_cpu import CpuBackend
    from shared.sim.backend_warp import WarpBackend

    model, n = build_mujoco_model(), 2
    pelvis, torso = model.body("pelvis").id, model.body("torso_link").id
    cpu, gpu = CpuBackend(model, n, nthread=1), WarpBackend(model, n, device=WARP_DEVICE)
    stand = torch.as_tensor(DEFAULT_JOINT_POS, dtype=torch.float64).expand(n, 29)
    for b in (cpu, gpu):
        b.state("ctrl")[:] = stand.to(b.state("ctrl"))
        mass, ipos = b.model_field("body_mass"), b.model_field("body_ipos")
        mass[1, pelvis] += 3.0
        ipos[1, torso, 0] += 0.025
        b.model_changed(torch.tensor([1], device=b.device))
        b.forward(torch.arange(n, device=b.device))
    phase = torch.linspace(0, math.pi, 29, dtype=torch.float64)
    err, previous = 0.0, stand
    for t in range(STEPS):
        target = stand + 0.2 * torch.sin(2 * math.pi * t / 25 + phase)
        sched = torch.stack([previous, target, target, target])  # one physics step of delay
        previous = target
        cpu.step(4, sched)
        gpu.step(4, sched.to(gpu.device))
        err = max(err, float((cpu.state("qpos") - gpu.state("qpos").double().cpu()).abs().max()))
    assert err < 1e-4, f"qpos error {err:.2e}"
    # the heavier env sits lower on its springy legs: the change is visible, and both backends agree on it
    z = cpu.state("qpos")[:, 2]
    assert float(z[0] - z[1]) > 1e-4
    cam = (cpu.derived("cam_xpos") - gpu.derived("cam_xpos").double().cpu()).abs().max()
    assert float(cam) < 1e-4
    assert not gpu.step(1).any()


@needs_warp
def test_per_env_model_fields_and_derived_constants_match_mujoco(rollout) -> None:
    """After the resets the warp model holds each env's friction, gains, mass and COM (the same as the CPU
    batch's), and the constants mj_setConst derives from mass and COM (subtree masses, inverse weights)
    are MuJoCo's for that env's model, not env 0's."""
    cpu_env, warp_env = rollout["envs"]["cpu"], rollout["envs"]["warp"]
    fields = ("geom_friction", "body_mass", "body_ipos", "actuator_gainprm", "actuator_biasprm")
    for name in fields:
        c = cpu_env.backend.model_field(name).double()
        g = warp_env.backend.model_field(name).double().cpu()
        torch.testing.assert_close(g, c, atol=1e-5, rtol=1e-6, msg=name)
    mass = warp_env.backend.model_field("body_mass").cpu()
    assert float((mass[:, warp_env.pelvis_id] - mass[0, warp_env.pelvis_id]).abs().max()) > 0.05  # per env
    m = warp_env.model
    for i in range(warp_env.num_envs):
        mi = copy.copy(m)
        mi.body_mass[:] = cpu_env.backend.model_field("body_mass")[i].numpy()
        mi.body_ipos[:] = cpu_env.backend.model_field("body_ipos")[i].numpy()
        mujoco.mj_setConst(mi, mujoco.MjData(mi))
        wm = {k: v[i].cpu().numpy() for k, v in warp_env.backend._model.items()}
        np.testing.assert_allclose(wm["body_subtreemass"], mi.body_subtreemass, rtol=1e-5)
        np.testing.assert_allclose(wm["dof_invweight0"], mi.dof_invweight0, rtol=2e-3, atol=1e-5)
        np.testing.assert_allclose(wm["body_invweight0"], mi.body_invweight0, rtol=2e-3, atol=1e-5)


@needs_warp
def test_overflow_guard_names_the_buffer_and_the_size_to_set(rollout) -> None:
    """Two robots standing on the terrain (~8 foot contacts, 24+ constraint rows each) in buffers too small
    for them: the step reports the buffer and a size that holds the scene; the default sizes hold it."""
    from shared.sim.backend_warp import BufferOverflow, WarpBackend

    env = rollout["envs"]["warp"]

    def standing(**sizes) -> WarpBackend:
        b = WarpBackend(env.model, 2, device="cpu", check_every=1, **sizes)
        b.state("qpos")[:] = env.backend.state("qpos")[:2]
        b.state("ctrl")[:] = env.backend.state("ctrl")[:2]
        b.forward(torch.arange(2))
        return b

    with pytest.raises(BufferOverflow, match=r"nconmax=2 contacts per env .* set env\.warp_nconmax >= \d+") as exc:
        standing(nconmax=2).step(4)
    need = int(str(exc.value).split("warp_nconmax >= ")[1].split(";")[0])
    standing(nconmax=need).step(4)  # the size it names is enough
    with pytest.raises(BufferOverflow, match=r"njmax=8 constraint rows per env, .* set env\.warp_njmax >= \d+") as exc:
        standing(njmax=8).step(4)
    need = int(str(exc.value).split("warp_njmax >= ")[1].split(";")[0])
    assert need > 8
    standing(njmax=need).step(4)
    standing().step(4)  # the defaults, sized from the model


@needs_warp
def test_depth_device_kernels_match_numba(terrain) -> None:
    """Same rays, same noise draws: the warp kernels give numba's hit/miss pattern exactly, depth within
    1e-4 m and the processed image (edge artifacts, dropout, Gaussian noise, blur, latency) within 1e-5."""
    from shared.sim.config import DepthConfig
    from shared.sim.depth import DepthCamera
    from shared.sim.heightmap import HeightMap

    field = Heightfield.load(terrain["heightfield"])
    cfg = build(DepthConfig, {"noise": {"level": 1.0, "edge_prob": 0.5, "dropout_prob": 0.05}})
    n = 64
    cams = {k: DepthCamera(cfg, HeightMap(field), n, torch.Generator().manual_seed(5), kernels=k)
            for k in ("numba", "warp")}
    g = torch.Generator().manual_seed(0)
    lo, hi = torch.tensor(field.origin), torch.tensor(field.origin) + torch.tensor(field.size_xy)
    for trial in range(3):  # the latency path: frame 2 and 3 read the previous image for delayed envs
        xy = lo - 0.5 + torch.rand(n, 2, generator=g, dtype=torch.float64) * (hi - lo + 1.0)  # some off the grid
        z = torch.as_tensor(field.height_at(xy[:, 0].numpy(), xy[:, 1].numpy())) + 0.3 + torch.rand(n, generator=g, dtype=torch.float64)
        yaw = (torch.rand(n, generator=g) * 2 - 1) * math.pi
        pitch = torch.rand(n, generator=g) * 1.7 - 0.3  # some look up, past the horizon
        rot = torch.stack([_look(float(y), float(p)) for y, p in zip(yaw, pitch, strict=True)]).reshape(n, 9)
        pos = torch.cat([xy, z[:, None]], dim=1).float()
        if trial == 0:
            for c in cams.values():
                c.reset(torch.arange(n))
        imgs = {k: c.render(pos, rot.float()) for k, c in cams.items()}
        a, b = cams["numba"].raw, cams["warp"].raw
        assert torch.equal(a < cfg.far, b < cfg.far), "hit/miss pattern differs"
        assert float((a - b).abs().max()) < 1e-4
        assert 0.2 < float((a < cfg.far).float().mean()) < 0.95  # hits and misses both
        assert float((imgs["numba"] - imgs["warp"]).abs().max()) < 1e-5
    assert cams["numba"].delayed.any() and not cams["numba"].delayed.all()


def _look(yaw: float, pitch: float) -> torch.Tensor:
    """[3, 3] camera-to-world rotation of a MuJoCo camera (x right, y up, -z forward) at yaw, pitch down."""
    fwd = torch.tensor([math.cos(yaw) * math.cos(pitch), math.sin(yaw) * math.cos(pitch), -math.sin(pitch)])
    left = torch.tensor([-math.sin(yaw), math.cos(yaw), 0.0])
    return torch.stack([-left, torch.linalg.cross(fwd, left), -fwd], dim=1)


@needs_warp
def test_warp_step_and_depth_make_no_host_transfer(rollout, monkeypatch) -> None:
    """The CUDA-configured step (overflow check deferred, as on a GPU) and the device depth render, run on
    warp's CPU device with every host read instrumented: none happens, and every output stays on the
    env's device."""
    import warp as wp

    env = rollout["envs"]["warp"]
    b, cam = env.backend, env.depth_camera
    b.check_every = 10**9  # CUDA's setting: no overflow read inside the step
    calls: list[str] = []

    def trap(name):
        def fail(*a, **k):
            calls.append(name)
            raise AssertionError(f"host transfer in the step: {name}")
        return fail

    for name in ("cpu", "numpy", "item", "tolist", "__bool__", "__float__", "__int__", "__index__"):
        monkeypatch.setattr(torch.Tensor, name, trap(f"Tensor.{name}"))
    monkeypatch.setattr(wp.array, "numpy", trap("wp.array.numpy"))
    monkeypatch.setattr(torch, "from_numpy", trap("torch.from_numpy"))
    with torch.inference_mode():
        b.state("ctrl").copy_(env.targets)
        failed = b.step(env.decimation, torch.stack([env.targets] * env.decimation))
        pos, mat = b.derived("cam_xpos")[:, env.cam_id], b.derived("cam_xmat")[:, env.cam_id]
        image = cam.render(pos, mat)
    monkeypatch.undo()
    assert not calls
    assert failed.device == image.device == cam.raw.device == env.device
    b.check_every = 1


def test_the_cpu_backend_and_numba_depth_do_not_import_warp() -> None:
    """The default path (CPU backend, numba depth) loads neither warp nor mujoco_warp."""
    import subprocess
    import sys
    from pathlib import Path

    code = ("import sys, torch\n"
            "from shared.config import build\n"
            "from shared.sim import EnvConfig, ParkourEnv\n"
            "env = ParkourEnv(build(EnvConfig, {'num_envs': 2, 'nthread': 1}))\n"
            "env.step(torch.zeros(2, 29))\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('warp', 'mujoco_warp')))\n")
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout
