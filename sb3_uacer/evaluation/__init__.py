"""Robustness evaluation, the training-stability metric and the tables; figures and report need matplotlib."""

from sb3_uacer.evaluation.metrics import (
    ConfidenceBand,
    MeanSE,
    confidence_band,
    mean_se,
    stability_over_seeds,
    training_stability,
)
from sb3_uacer.evaluation.robustness import (
    RobustnessEvalCallback,
    RobustnessRecord,
    episode_seed,
    evaluate_robustness,
    load_robustness_record,
    sweep_seed,
)
from sb3_uacer.evaluation.tables import latex_table, markdown_table, rank_marks
from sb3_uacer.evaluation.worst_case import (
    EvaluationResult,
    evaluate_against,
    train_worst_case_adversary,
    worst_case_evaluation,
)

__all__ = [
    "ConfidenceBand",
    "EvaluationResult",
    "MeanSE",
    "RobustnessEvalCallback",
    "RobustnessRecord",
    "confidence_band",
    "episode_seed",
    "evaluate_against",
    "evaluate_robustness",
    "latex_table",
    "load_robustness_record",
    "markdown_table",
    "mean_se",
    "rank_marks",
    "stability_over_seeds",
    "sweep_seed",
    "train_worst_case_adversary",
    "training_stability",
    "worst_case_evaluation",
]
