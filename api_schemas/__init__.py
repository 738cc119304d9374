"""The wire contract shared by the engine, the workers and the service.

Pure pydantic: imports neither JAX, nor FastAPI, nor Redis.
"""

from api_schemas.errors import InputProblem
from api_schemas.jobs import TERMINAL_STATES, JobList, JobState, JobStatus
from api_schemas.report import Metrics, Report, SolverReport
from api_schemas.spec import JobSpec, OutputKind, ReconOptions, load_json, parse_spec
from api_schemas.systems import SYSTEMS
from api_schemas.systems.coded_exposure import CodedExposureModel
from api_schemas.systems.flexible_voxels import FlexibleVoxelsModel
from api_schemas.systems.p2c2 import P2C2Model

__all__ = [
    "SYSTEMS",
    "TERMINAL_STATES",
    "CodedExposureModel",
    "FlexibleVoxelsModel",
    "InputProblem",
    "JobList",
    "JobSpec",
    "JobState",
    "JobStatus",
    "Metrics",
    "OutputKind",
    "P2C2Model",
    "ReconOptions",
    "Report",
    "SolverReport",
    "load_json",
    "parse_spec",
]
