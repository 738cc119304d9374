"""Trace.absorb: one merge of a reconstruction's solves that keeps every history in order."""

from __future__ import annotations

from engine.solvers.driver import Trace


def _trace(name: str, n: int, start: float) -> Trace:
    return Trace(
        solver=name,
        iterations=n,
        residual_history=[start + i for i in range(n)],
        objective_history=[10 * start + i for i in range(n)],
        change_history=[100 * start + i for i in range(n)],
        compile_s=0.5,
        solve_s=n,
    )


def test_absorb_appends_every_history_and_sums_the_counts() -> None:
    first, later = _trace("a", 2, 1.0), _trace("b", 3, 5.0)
    first.absorb(later)
    assert first.iterations == 5
    assert first.compile_s == 1.0 and first.solve_s == 5
    assert first.residual_history == [1.0, 2.0, 5.0, 6.0, 7.0]
    assert first.objective_history == [10.0, 11.0, 50.0, 51.0, 52.0]
    assert first.change_history == [100.0, 101.0, 500.0, 501.0, 502.0]
    assert first.solver == "a"


def test_absorb_an_earlier_solve_puts_its_histories_first() -> None:
    later, first = _trace("b", 2, 5.0), _trace("a", 1, 1.0)
    later.absorb(first, earlier=True)
    assert later.residual_history == [1.0, 5.0, 6.0]
    assert later.objective_history == [10.0, 50.0, 51.0]
    assert later.change_history == [100.0, 500.0, 501.0]
