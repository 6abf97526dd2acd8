"""Judging an evolved hand (docs/design.md, 'Judging an evolved hand'; thesis ch. 4.1 and ch. 5).

Each sample (trial) of a hand gets one outcome class, `fitness.classify`, from the thresholds in
`[fitness]` of the config:

- **hold** (grab and hold): the object's highest centre height gain reached
  `fitness.lifted_height` (2 cm, *ours*) and at the end it is still `fitness.held_height` (2 cm,
  *ours*) above its start, off the ground (lowest point more than `fitness.ground_tolerance`
  above z = 0) and within the palm radius of the palm axis, held as a hand holds: its centre
  below the palm's underside and a block touching it (at the last control decision);
- **riding** (*ours*): everything a hold needs but the last: the object rides on or above the
  palm (carried on the hand's back, or on blocks through the palm) or no block touches it (in
  flight after a throw). A physical hand holds nothing that way: no credit, and counted apart
  (`riding_census`) so that a loophole shows;
- **drop** (grab then drop): lifted as above, then not held at the end;
- **fail**: never lifted, or the simulation blew up (`unstable`).

Credit per sample is the thesis's: full (1) for hold, half (0.5) for drop, none (0) for fail and
riding; a hand's credit is the mean over its samples (each of 4 samples is worth 25%, a sphere's
single sample 100%).

A hand's **category** (thesis fig. 4.2: 28% / 39% / 33% of its 120 hands):

- `all`: held in every sample ("can grab the object in all samples without dropping it");
- `none`: lifted in fewer than two samples ("could not grab the object and lift it at all");
- `some`: everything else: lifted in at least two samples but not held in all (the thesis,
  section 4.1: "lifted the object in at least two of the four samples"). A sphere has one
  sample, so for it `some` is lifted (a drop) and `none` never lifted. A riding sample counts as
  not lifted (it is no grasp); so does a fail.

The success rate is the fraction of samples held; drop and fail rates likewise.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, NamedTuple

import numpy as np

from .config import Config
from .fitness import CLASS_NAMES, CREDIT, DROP, FAIL, HOLD, RIDING, Outcome, classify, credit

ALL, SOME, NONE = "all", "some", "none"
CATEGORIES = (ALL, SOME, NONE)
CATEGORY_LABELS = {
    ALL: "held in all samples",
    SOME: "lifted in 2+ samples",
    NONE: "lifted in under 2 samples",
}
# The thesis's breakdown of its 120 hands (fig. 4.2) and its per-object success: the share of
# an object's hands that held in all samples (82% / 15% / 3% / 0% of the 28% of 120 hands that
# held in all samples are 28, 5, 1 and 0 of each object's 30 hands).
THESIS_CATEGORIES = {ALL: 0.28, SOME: 0.39, NONE: 0.33}
THESIS_OBJECT_SUCCESS = {"sphere": 0.93, "capsule": 0.17, "box": 0.03, "cylinder": 0.0}


class Judgement(NamedTuple):
    """Per-hand judging of outcomes [..., S]; fields have the batch shape [...] unless noted."""

    classes: np.ndarray  # int8[..., S], fitness.HOLD / DROP / FAIL
    credit: np.ndarray  # float64[...], mean thesis credit, in [0, 1]
    category: np.ndarray  # str[...], 'all' / 'some' / 'none'
    success_rate: np.ndarray  # float64[...], fraction of samples held
    drop_rate: np.ndarray  # float64[...], fraction lifted then dropped
    fail_rate: np.ndarray  # float64[...], fraction never lifted (or unstable)
    riding_rate: np.ndarray  # float64[...], fraction "held" on or above the palm, or untouched


def categorize(classes) -> np.ndarray:
    """The category ('all', 'some', 'none') of each hand from its classes [..., S]."""
    c = np.asarray(classes)
    held_all = np.all(c == HOLD, axis=-1)
    lifted = np.sum((c == HOLD) | (c == DROP), axis=-1)
    never = lifted < min(2, c.shape[-1])
    return np.where(held_all, ALL, np.where(never, NONE, SOME))


def judge_classes(classes) -> Judgement:
    """Judgement of hands from their sample classes int[..., S]."""
    c = np.asarray(classes, np.int8)
    if c.ndim == 0 or c.shape[-1] == 0:
        raise ValueError(f"classes must have a sample axis with at least one sample, got "
                         f"shape {c.shape}")
    return Judgement(
        classes=c,
        credit=np.asarray(credit(c), np.float64),
        category=categorize(c),
        success_rate=np.mean(c == HOLD, axis=-1),
        drop_rate=np.mean(c == DROP, axis=-1),
        fail_rate=np.mean(c == FAIL, axis=-1),
        riding_rate=np.mean(c == RIDING, axis=-1),
    )


def judge(outcome: Outcome, cfg: Config) -> Judgement:
    """Judgement of hands from their per-sample outcomes [..., S] (thresholds: cfg.fitness)."""
    return judge_classes(classify(outcome, cfg))


def class_counts(classes) -> dict[str, Any]:
    """A table row of trials: counts and rates of hold, drop, fail and the mean credit.

    `classes` is int[...] (all trials pooled); an empty set gives zero counts and NaN rates.
    """
    c = np.asarray(classes).reshape(-1)
    n = int(c.size)
    row: dict[str, Any] = {"trials": n}
    for code in (HOLD, DROP, FAIL, RIDING):
        row[CLASS_NAMES[code]] = int(np.sum(c == code))
    rate = (lambda k: row[k] / n) if n else (lambda k: float("nan"))
    row["success_rate"] = rate("hold")
    row["drop_rate"] = rate("drop")
    row["fail_rate"] = rate("fail")
    row["riding_rate"] = rate("riding")
    row["credit"] = (float(np.mean([CREDIT[int(x)] for x in c])) if n else float("nan"))
    return row


def category_breakdown(categories: Iterable[str]) -> dict[str, float]:
    """Fraction of hands in each category (keys CATEGORIES); NaN for no hands."""
    cats = list(categories)
    n = len(cats)
    return {k: (sum(c == k for c in cats) / n if n else float("nan")) for k in CATEGORIES}


def riding_census(classes) -> int:
    """How many samples of `classes` (int[...]) ride: 'held' on or above the palm, or
    untouched (the loopholes a physical hand does not have)."""
    return int(np.sum(np.asarray(classes) == RIDING))


def class_names(classes) -> list[str]:
    """'hold' / 'drop' / 'fail' / 'riding' for each class code, flattened."""
    return [CLASS_NAMES[int(x)] for x in np.asarray(classes).reshape(-1)]
