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


class Provenance(BaseModel):
    """Where the result came from: enough to say which inputs, settings and code made it."""

    inputs_sha256: dict[str, str] = Field(
        description="per input role, the SHA-256 of the file as uploaded (or as given to recon run)"
    )
    spec: dict[str, Any] = Field(description="the spec as run, every default filled in")
    versions: dict[str, str | None] = Field(
        description="recon, jax, jaxlib, numpy and Python (null: not installed as a package)"
    )
    git_commit: str | None = Field(
        default=None, description="the checkout's HEAD when the code runs from one"
    )
    device: str = Field(description="the JAX device the solve ran on, platform:kind")
    host: str = Field(description="the host name of the machine that ran it")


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
    provenance: Provenance | None = None
    finished_early: bool = Field(
        default=False,
        description="True when a finish was asked for while the job ran (POST "
        "/v1/jobs/{id}/finish): the outputs are the iterate reached then.",
    )
