"""Joint PPO + AMP + future prediction on rsl-rl-lib (``class_name: "stages.train.algorithms.joint_ppo:JointPPO"``)."""

from stages.train.algorithms.amp_storage import AmpRolloutStorage
from stages.train.algorithms.discriminator import AmpDiscriminator, style_reward
from stages.train.algorithms.joint_ppo import AmpConfig, JointPPO, PredictionConfig
from stages.train.algorithms.prediction_loss import advantage_weights, prediction_loss, prediction_targets
from stages.train.algorithms.reference_motions import ReferenceMotions, load_reference_motions

__all__ = [
    "AmpConfig",
    "AmpDiscriminator",
    "AmpRolloutStorage",
    "JointPPO",
    "PredictionConfig",
    "ReferenceMotions",
    "advantage_weights",
    "load_reference_motions",
    "prediction_loss",
    "prediction_targets",
    "style_reward",
]
