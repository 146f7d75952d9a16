"""Actors selectable by rsl-rl config (``class_name: "shared.models.<module>:<Class>"``).

- ``parkourformer:ParkourFormerActor``: the paper's actor (and its Table 3 ablations by switches).
- ``baselines:MLPActor``, ``baselines:MoEActor``, ``baselines:TransformerActor``: Table 1 baselines.

The critic is rsl-rl's own ``rsl_rl.models:MLPModel`` on the privileged "critic" set.
"""

from shared.models.baselines import MLPActor, MoEActor, TransformerActor
from shared.models.onnx_export import OnnxPolicy, export_onnx
from shared.models.parkourformer import ParkourFormerActor
from shared.models.policy_model import PolicyModel

__all__ = [
    "MLPActor",
    "MoEActor",
    "OnnxPolicy",
    "ParkourFormerActor",
    "PolicyModel",
    "TransformerActor",
    "export_onnx",
]
