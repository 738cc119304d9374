"""The minimum of a score over a weight, searched on a log grid: from a starting weight, steps
of `factor` towards the side that scores lower until the score rises again (or `max_steps`
steps are taken). For scores with one minimum over the weight, as a cross-validation error is
in practice; every trial is kept for the report."""

from __future__ import annotations

from collections.abc import Callable


def log_bracket_minimum(
    score: Callable[[float], float], start: float, factor: float = 2.0, max_steps: int = 10
) -> tuple[float, dict[float, float], str]:
    """(the best weight tried, every trial's score, how the search ended)."""
    if start <= 0 or factor <= 1:
        raise ValueError("the search needs a positive start and a factor above 1")
    trials = {start: score(start)}
    for direction in (factor, 1 / factor):
        weight = start
        for _ in range(max_steps):
            weight = weight * direction
            trials[weight] = score(weight)
            if trials[weight] >= min(v for w, v in trials.items() if w != weight):
                break
        best = min(trials, key=trials.get)
        if best != start:  # it went down this way: the other side cannot be lower
            break
    best = min(trials, key=trials.get)
    if best in (min(trials), max(trials)):  # only when max_steps ran out on a falling score
        ended = f"at the edge of the search ({max_steps} steps of x{factor:g}): it still fell"
    else:
        ended = "bracketed: the weights either side score higher"
    return best, trials, ended
