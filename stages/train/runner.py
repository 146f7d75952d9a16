"""rsl-rl's OnPolicyRunner, with checkpoints that load safely.

rsl-rl's own ``load`` unpickles (``weights_only=False``); checkpoints here hold
only tensors and plain containers, so they load with ``weights_only=True``.
"""

from __future__ import annotations

from rsl_rl.runners import OnPolicyRunner

from shared.checkpoints import load_checkpoint


class TrainRunner(OnPolicyRunner):
    """OnPolicyRunner whose checkpoints load with ``weights_only=True`` and carry the command envelope."""

    def save(self, path: str, infos: dict | None = None) -> None:
        """rsl-rl's checkpoint, with infos["command_envelope"] (the deploy stage clamps commands to it)."""
        cc = getattr(getattr(self.env, "cfg", None), "commands", None)
        if cc is not None and hasattr(self.env, "command_level"):
            r = cc.ranges(self.env.command_level)
            infos = {**(infos or {}), "command_envelope": {k: [float(v[0]), float(v[1])] for k, v in r.items()}
                     | {"goal_speed_max": [0.0, float(cc.lin_vel_x[1])]}}
        support = getattr(self.env, "support", None)
        if support is not None and hasattr(support, "pace"):  # the assist's adaptive level (stages/train/assist.py)
            infos = {**(infos or {}), "support_pace": float(support.pace)}
        super().save(path, infos)

    def load(self, path: str, load_cfg: dict | None = None, strict: bool = True,
             map_location: str | None = None) -> dict:
        """Restore the algorithm (actor, critic, optimisers, discriminator) and the iteration counter."""
        loaded = load_checkpoint(path, map_location or self.device)
        if self.alg.load(loaded, load_cfg, strict):
            # Continue after the saved iteration rather than repeating it.
            self.current_learning_iteration = int(loaded["iter"]) + 1
            self.alg.num_updates = self.current_learning_iteration  # iteration-gated terms (symmetry.start_iteration)
        return loaded.get("infos") or {}
