"""Robust adversarial training: the alternating trainer, its methods, optimisers and curricula."""

from sb3_uacer.adversarial.callbacks import CheckpointEveryIterations, IterationCallback
from sb3_uacer.adversarial.cat import CAT
from sb3_uacer.adversarial.methods import METHODS, RARL, AdversarialMethod, Phase, PlainSAC, make_method
from sb3_uacer.adversarial.mixedne_ld import MixedNEActor, MixedNELD
from sb3_uacer.adversarial.qarl import QARL
from sb3_uacer.adversarial.qarl_teacher import QARLTemperatureTeacher
from sb3_uacer.adversarial.sgld import PreconditionedSGLD
from sb3_uacer.adversarial.trainer import AdversarialTrainer

__all__ = [
    "CAT",
    "METHODS",
    "QARL",
    "RARL",
    "AdversarialMethod",
    "AdversarialTrainer",
    "CheckpointEveryIterations",
    "IterationCallback",
    "MixedNEActor",
    "MixedNELD",
    "Phase",
    "PlainSAC",
    "PreconditionedSGLD",
    "QARLTemperatureTeacher",
    "make_method",
]
