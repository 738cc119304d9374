"""engine.reconstruct(spec, inputs) -> Result(array, report): the engine's one entry point."""

from __future__ import annotations

import resource
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from api_schemas import JobSpec, Report, SolverReport, parse_spec
from api_schemas.inputs import check_inputs, first_bad_index
from engine import live, runtime
from engine.errors import SolverDiverged
from engine.metrics import compare
from engine.solvers.driver import ProgressCallback
from engine.systems import SOLVE


@dataclass
class Result:
    array: np.ndarray
    report: Report
    extras: dict[str, np.ndarray] = field(default_factory=dict)


def _peak_memory_mb() -> float:
    # ru_maxrss is in KiB on Linux: the process's peak resident set so far.
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def reconstruct(
    spec: JobSpec | dict[str, Any] | str,
    inputs: dict[str, np.ndarray],
    progress: ProgressCallback | None = None,
) -> Result:
    runtime.configure()
    if not isinstance(spec, JobSpec):
        spec = parse_spec(spec)
    inputs = {role: np.asarray(a) for role, a in inputs.items()}
    result_shape = check_inputs(spec, inputs)
    dtype = runtime.real_dtype(spec.recon.precision)

    t0 = time.perf_counter()
    outcome = SOLVE[spec.system](spec, inputs, dtype, progress)
    for name, array in {"result": outcome.x, **outcome.extras}.items():
        if np.issubdtype(array.dtype, np.floating) and first_bad_index(array) is not None:
            raise SolverDiverged(f"{spec.system} {name}", outcome.trace.iterations)
    total = time.perf_counter() - t0

    t_metrics = time.perf_counter()
    metrics = None
    if "ground_truth" in inputs:
        colour = getattr(spec.model, "bayer", None) is not None
        metrics = compare(outcome.x, inputs["ground_truth"].astype(np.float64), colour)
    t_metrics = time.perf_counter() - t_metrics
    trace = outcome.trace
    report = Report(
        system=spec.system,
        result_shape=list(result_shape),
        input_shapes={r: list(a.shape) for r, a in inputs.items()},
        precision=spec.recon.precision,
        model=outcome.model,
        solver=SolverReport(
            name=trace.solver,
            iterations=trace.iterations,
            stop_reason=trace.stop_reason,
            step_size=trace.step_size,
            residual_history=trace.residual_history,
            objective_history=trace.objective_history,
        ),
        residual=outcome.residual,
        timings_s={
            "compile": trace.compile_s,
            "solve": trace.solve_s,
            "metrics": t_metrics,
            "engine": total + t_metrics,
        },
        peak_memory_mb=_peak_memory_mb(),
        metrics=metrics,
        warnings=outcome.warnings,
        finished_early=live.finished_early(),
    )
    if report.finished_early:
        report.warnings.append(
            "finished early on request: the outputs are the iterate reached when the finish "
            "was asked for, not the end of the planned solve."
        )
    return Result(array=outcome.x.reshape(result_shape), report=report, extras=outcome.extras)
