"""Actors selectable by rsl-rl config (``class_name: "stages.train.models.<module>:<Class>"``).

- ``parkourformer:ParkourFormerActor``: the paper's actor (and its Table 3 ablations by switches).
- ``baselines:MLPActor``, ``baselines:MoEActor``, ``baselines:TransformerActor``: Table 1 baselines.

The critic is rsl-rl's own ``rsl_rl.models:MLPModel`` on the privileged "critic" set.
"""

from stages.train.models.baselines import MLPActor, MoEActor, TransformerActor
from stages.train.models.onnx_export import OnnxPolicy, export_onnx
from stages.train.models.parkourformer import ParkourFormerActor
from stages.train.models.policy_model import PolicyModel

__all__ = [
    "MLPActor",
    "MoEActor",
    "OnnxPolicy",
    "ParkourFormerActor",
    "PolicyModel",
    "TransformerActor",
    "export_onnx",
]
