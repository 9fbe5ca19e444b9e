"""Evaluation of place recognition: confidence, PR curves, recall@K, R@100P, scorer, display."""

from ._display import SequentialPRDisplay
from ._scorer import make_sequential_pr_scorer, predict_with_confidence
from ._sequential import (
    recall_at_1,
    recall_at_100_precision,
    recall_at_k,
    sequential_pr_auc,
    sequential_precision_recall_curve,
)

__all__ = [
    "SequentialPRDisplay",
    "make_sequential_pr_scorer",
    "predict_with_confidence",
    "recall_at_1",
    "recall_at_100_precision",
    "recall_at_k",
    "sequential_pr_auc",
    "sequential_precision_recall_curve",
]
