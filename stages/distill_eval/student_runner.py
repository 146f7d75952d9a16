"""rsl-rl's DistillationRunner with checkpoints that load with ``weights_only=True`` and read as train's.

Subclassed because (1) rsl-rl's ``load`` unpickles (``weights_only=False``); (2) the student checkpoint
also carries ``actor_state_dict`` (the student), so the evaluation harness and deploy read it like a
train checkpoint, which rsl-rl's ``Distillation.load`` would then mistake for a teacher-only RL
checkpoint; (3) p's schedule must follow the runner's iteration counter on resume.
"""

from __future__ import annotations

import torch
from rsl_rl.runners import DistillationRunner

from shared.checkpoints import load_checkpoint
from stages.distill_eval.dagger import DAgger


class StudentRunner(DistillationRunner):
    """DistillationRunner: safe loading, harness-readable student checkpoints, p resumed with the iteration."""

    alg: DAgger

    def save(self, path: str, infos: dict | None = None) -> None:
        """rsl-rl's checkpoint (student, teacher, optimiser, iter) plus actor_state_dict = the student."""
        saved = self.alg.save()
        saved["actor_state_dict"] = saved["student_state_dict"]
        saved["iter"] = self.current_learning_iteration
        saved["infos"] = infos
        torch.save(saved, path)
        self.logger.save_model(path, self.current_learning_iteration)

    def load(self, path: str, load_cfg: dict | None = None, strict: bool = True,
             map_location: str | None = None) -> dict:
        """A train checkpoint loads as the teacher; a student checkpoint restores everything and the iteration."""
        loaded = load_checkpoint(path, map_location or self.device)
        if not ({"actor_state_dict", "student_state_dict"} & set(loaded)):
            raise ValueError(f"{path}: neither a train checkpoint (actor_state_dict) nor a student checkpoint")
        if load_cfg is None:
            student = "student_state_dict" in loaded
            load_cfg = {"student": student, "teacher": True, "optimizer": student, "iteration": student}
        try:
            if self.alg.load(loaded, load_cfg, strict):
                # Continue after the saved iteration rather than repeating it.
                self.current_learning_iteration = int(loaded["iter"]) + 1
        except RuntimeError as exc:  # state_dict shapes of another model
            raise ValueError(f"{path}: does not fit the distillation's models ({exc})") from None
        return loaded.get("infos") or {}

    def learn(self, num_learning_iterations: int, init_at_random_ep_len: bool = False) -> None:
        """rsl-rl's loop, with p's schedule at the runner's (possibly resumed) iteration."""
        self.alg.iteration = self.current_learning_iteration
        super().learn(num_learning_iterations, init_at_random_ep_len)
