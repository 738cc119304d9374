"""report.json: what the solver did, what model it chose and why, and how well it fits."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field


class SolverReport(BaseModel):
    name: str
    iterations: int
    stop_reason: str
    step_size: float | None = None
    residual_history: list[float] = Field(
        default_factory=list, description="||y - A x|| / ||y|| entering each iteration"
    )
    objective_history: list[float] = Field(
        default_factory=list,
        description="the objective after each iteration, where the solver "
        "minimises one (empty for GAP, whose denoiser is a plug-in)",
    )


class Metrics(BaseModel):
    psnr: float = Field(
        description="dB, per frame then averaged; peak = max |ground_truth|; null in report.json "
        "when the result equals the ground truth (infinite)"
    )
    ssim: float | None = Field(
        description="scikit-image SSIM per frame, averaged; null for frames under 7 x 7"
    )
    nrmse: float = Field(description="||x - gt|| / ||gt||")
    psnr_peak: float


class Report(BaseModel):
    system: str
    result_shape: list[int]
    input_shapes: dict[str, list[int]]
    precision: str
    model: dict[str, Any] = Field(
        description="The model the engine used, with the reason for every automatic choice."
    )
    solver: SolverReport
    residual: float = Field(description="||A x - y|| / ||y|| in the input's units")
    timings_s: dict[str, float]
    peak_memory_mb: float
    metrics: Metrics | None = None
    warnings: list[str] = Field(default_factory=list)
    finished_early: bool = Field(
        default=False,
        description="True when a finish was asked for while the job ran (POST "
        "/v1/jobs/{id}/finish): the outputs are the iterate reached then.",
    )
