"""coded_exposure's quality levels: which non-local low-rank schedule follows GAP-TV.

- fast: none (GAP-TV alone, the published recipe).
- balanced: 5 rounds of 5 GAP iterations, noise level 20/255 -> 3/255, groups of 16 8x8
  patches from +-6 px in the same and neighbouring frames, the one-step WNNM weights.
- best: DeSCI's schedule made cheaper. Its high starting level (100/255: the GAP-TV start
  carries structured errors that a low level keeps), the weighted nuclear norm at its fixed
  point with c = sqrt(2), and patches matched across +-2 frames (the moving scenes' groups
  need them) follow DeSCI; fewer, longer rounds (9 of 12 iterations, matching anew per round
  rather than every iteration), groups of 16 and the groups' singular vectors recomputed
  every second iteration (eigen_every) cost a fraction of its time. Chosen on the first
  snapshots of Drop, Runner, Traffic (mean dB, s a snapshot, measured side by side):
  7 rounds decomposing every iteration 35.99 at 55 s; every second 35.95 at 37 s, every
  third 35.85 at 32 s; 9 rounds every second 36.12 at 42 s; 11 every second 36.20 at 61 s,
  every third 36.18 at 53 s.
- auto: balanced without a time budget; with one, the best schedule shortened to fit it
  (its level falls faster), balanced's when only one of its cheaper rounds fits, fast when
  not even that. A round's cost is what it took when this process last ran that level on a
  capture of this shape, else a multiple of GAP-TV's time (which varies more from run to run).
"""

from __future__ import annotations

from typing import NamedTuple

from engine.priors.nonlocal_lowrank import NonlocalConfig


class NonlocalPlan(NamedTuple):
    level: str
    sigma_start: float  # internal [0, 1] scale
    sigma_end: float
    rounds: int
    iterations_per_round: int
    config: NonlocalConfig
    # one round's cost in GAP-TV solves (40 TV iterations), measured on 256x256 snapshots on
    # this project's 2-core machines: how `auto` decides whether a budget leaves room
    round_cost_in_gap_tv: float


BALANCED = NonlocalPlan(
    "balanced",
    20 / 255,
    3 / 255,
    rounds=5,
    iterations_per_round=5,
    config=NonlocalConfig(patch=8, stride=6, radius=6, frames_apart=1, group=16, shrink=1.0),
    round_cost_in_gap_tv=18.0,
)
BEST = NonlocalPlan(
    "best",
    100 / 255,
    3 / 255,
    rounds=9,
    iterations_per_round=12,
    config=NonlocalConfig(
        patch=8,
        stride=6,
        radius=6,
        frames_apart=2,
        group=16,
        shrink=2**0.5,
        rule="fixed_point",
        eigen_every=2,
    ),
    round_cost_in_gap_tv=24.0,  # measured 22 (28 before eigen_every 2); balanced 15.6 that day
)
PLANS = {"balanced": BALANCED, "best": BEST}

# (level, capture shape) -> seconds one round took when it last ran in this process: a worker
# that has run a shape once plans the next from what it measured, not from the GAP-TV multiple
_ROUND_SECONDS: dict[tuple, float] = {}
_REMEMBERED_SHAPES = 64


def remember_round(level: str, shape: tuple, seconds: float) -> None:
    _ROUND_SECONDS.pop((level, shape), None)
    _ROUND_SECONDS[(level, shape)] = seconds
    while len(_ROUND_SECONDS) > _REMEMBERED_SHAPES:
        _ROUND_SECONDS.pop(next(iter(_ROUND_SECONDS)))


def round_seconds(plan: NonlocalPlan, shape: tuple, gap_tv_s: float) -> float:
    return _ROUND_SECONDS.get((plan.level, shape), plan.round_cost_in_gap_tv * gap_tv_s)


def choose_plan(
    quality: str, budget_left: float | None, gap_tv_s: float, shape: tuple = ()
) -> tuple[NonlocalPlan | None, str]:
    """The schedule for recon.quality, given what the budget leaves after GAP-TV (None: no
    budget), GAP-TV's own time and the capture's shape; None: GAP-TV alone. The reason says
    why."""
    if quality == "fast":
        return None, "recon.quality fast: GAP-TV alone"
    if quality in PLANS:
        return PLANS[quality], f"recon.quality {quality}"
    if budget_left is None:
        return BALANCED, "auto: quality mode (balanced), no time budget given"
    for plan in (BEST, BALANCED):
        one_round = round_seconds(plan, shape, gap_tv_s)
        if budget_left >= one_round:
            return plan, (
                f"auto: the {plan.level} schedule, planned to fit the "
                f"{budget_left:.3g} s the budget leaves after GAP-TV (one round about "
                f"{one_round:.3g} s here)"
            )
    return None, (
        f"auto: fast mode, GAP-TV alone: the budget leaves {max(budget_left, 0):.3g} s after "
        f"GAP-TV, less than one non-local low-rank round (about "
        f"{round_seconds(BALANCED, shape, gap_tv_s):.3g} s here)"
    )
