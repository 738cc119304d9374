"""One reconstruction from input files to output files: what a job does and `recon run` does.

Imports the engine lazily, so importing this module never initialises JAX.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from api_schemas import JobSpec, Report
from recon_io import read_array, read_inputs, write_outputs
from recon_io.writers import write_extras, write_report


def run_files(
    spec: JobSpec,
    input_paths: dict[str, Path],
    out_dir: Path,
    progress: Callable[[float], None] | None = None,
    stage: Callable[[str], None] | None = None,
    stored: bool = False,
    inputs_sha256: dict[str, str] | None = None,
) -> Report:
    """stored: the inputs are the service's stored arrays, already read with the spec's
    `inputs` (key, axes) and moved to canonical order when they were uploaded.
    inputs_sha256: the inputs' digests as uploaded (the service's); else the files'."""
    stage = stage or (lambda _name: None)
    t_start = time.perf_counter()
    stage("load")
    if stored:
        arrays = {role: read_array(path, role) for role, path in input_paths.items()}
    else:
        arrays = read_inputs(spec, input_paths)
    t_loaded = time.perf_counter()

    stage("solve")
    import engine  # JAX is initialised here, in the process that runs the job

    t_imported = time.perf_counter()
    result = engine.reconstruct(spec, arrays, progress=progress)
    t_solved = time.perf_counter()

    stage("write")
    colour = getattr(spec.model, "bayer", None) is not None
    write_outputs(out_dir, result.array, spec.outputs, colour)
    write_extras(out_dir, result.extras)
    t_written = time.perf_counter()

    report = result.report
    from workers.provenance import file_sha256, provenance

    if inputs_sha256 is None:
        inputs_sha256 = {role: file_sha256(path) for role, path in input_paths.items()}
    report.provenance = provenance(spec, inputs_sha256)
    engine_s = report.timings_s
    known = engine_s["compile"] + engine_s["solve"] + engine_s["metrics"]
    report.timings_s = {
        "load": t_loaded - t_start,
        # importing JAX (first job of a process), input checks, data scaling, device transfer
        "setup": (t_imported - t_loaded) + max(0.0, engine_s["engine"] - known),
        "compile": engine_s["compile"],
        "solve": engine_s["solve"],
        "metrics": engine_s["metrics"],
        "write": t_written - t_solved,
        "total": t_written - t_start,
    }
    write_report(out_dir, report)
    return report
