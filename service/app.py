"""FastAPI app: submit a capture, poll its job, download its outputs."""

from __future__ import annotations

import re
import shutil
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse
from rq.exceptions import NoSuchJobError
from rq.job import Job
from rq.serializers import JSONSerializer
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import UploadFile
from starlette.exceptions import HTTPException as StarletteHTTPException

from api_schemas import InputProblem, JobSpec, JobStatus, parse_spec
from api_schemas.inputs import check_inputs, check_known_roles, check_role_names
from jobqueue import connect, job_queue, job_status
from jobqueue.connection import JOB_FUNCTION
from recon_io import read_array
from recon_io.store import JobStore
from service.limits import BodyLimitMiddleware, BodyTooLarge
from service.problems import Problem, problem_response
from service.settings import Settings

# Output names are made by the workers, never by a client; this pattern admits only those.
DOWNLOADABLE = re.compile(r"^[a-z][a-z0-9_]*\.(npy|tif|png|json)$")
MEDIA_TYPES = {
    ".npy": "application/octet-stream",
    ".tif": "image/tiff",
    ".png": "image/png",
    ".json": "application/json",
}


def _validate_and_store(
    store: JobStore, job_id: str, spec: JobSpec, uploads: dict[str, Path], max_elements: int
) -> None:
    check_role_names(spec, list(uploads))
    arrays: dict[str, np.ndarray] = {
        role: read_array(path, role, max_elements=max_elements) for role, path in uploads.items()
    }
    check_inputs(spec, arrays)
    store.save_job(job_id, spec, arrays)


async def _save_upload(upload: UploadFile, dest: Path) -> None:
    with dest.open("wb") as f:
        while chunk := await upload.read(1 << 20):
            f.write(chunk)


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    store = JobStore(settings.data_dir)
    redis = connect(settings.redis_url)
    queue = job_queue(redis)

    app = FastAPI(title="recon", version="0.1.0")

    @app.exception_handler(Problem)
    async def _problem(request: Request, exc: Problem) -> JSONResponse:
        return problem_response(exc.status, exc.detail, request.url.path, **exc.extensions)

    @app.exception_handler(InputProblem)
    async def _input_problem(request: Request, exc: InputProblem) -> JSONResponse:
        return problem_response(422, exc.detail, request.url.path, role=exc.role)

    @app.exception_handler(BodyTooLarge)
    async def _too_large(request: Request, exc: BodyTooLarge) -> JSONResponse:
        return problem_response(
            413,
            f"the upload is over the limit of {exc.limit} bytes; send a smaller capture or "
            "split it into several jobs.",
            request.url.path,
        )

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        if exc.status_code == 404 and detail == "Not Found":
            detail = f"there is nothing at {request.url.path}; see /docs for the API."
        return problem_response(exc.status_code, detail, request.url.path)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first.get("loc", ()))
        return problem_response(422, f"{where}: {first.get('msg')}.", request.url.path)

    def _fetch(job_id: str) -> Job:
        if not store.valid_id(job_id):
            raise Problem(404, f"there is no job {job_id!r}.")
        try:
            return Job.fetch(job_id, connection=redis, serializer=JSONSerializer)
        except NoSuchJobError:
            raise Problem(404, f"there is no job {job_id!r}.") from None

    def _status(job: Job) -> JobStatus:
        return job_status(job, store.list_outputs(job.id))

    @app.get("/v1/schema")
    async def schema() -> dict:
        """JSON Schema of the job spec."""
        return JobSpec.model_json_schema()

    @app.get("/v1/healthz")
    async def healthz() -> dict:
        redis.ping()
        return {"status": "ok"}

    @app.post("/v1/jobs", status_code=202, response_model=JobStatus)
    async def submit(request: Request) -> JSONResponse:
        length = request.headers.get("content-length")
        if length is not None and length.isdigit() and int(length) > settings.max_upload_bytes:
            raise BodyTooLarge(settings.max_upload_bytes)
        content_type = request.headers.get("content-type", "")
        if not content_type.startswith("multipart/form-data"):
            raise Problem(
                422,
                "send the capture as multipart/form-data: a 'spec' part (JSON) and one file part "
                "per input role.",
            )
        form = await request.form(max_files=32, max_fields=8, max_part_size=1 << 20)
        job_id = store.new_id()
        staging = store.staging_dir(job_id)
        try:
            raw_spec = form.get("spec")
            if raw_spec is None:
                raise InputProblem(
                    "the 'spec' part is missing; send the job spec JSON as a form field named "
                    "'spec'."
                )
            if isinstance(raw_spec, UploadFile):
                raw_spec = await raw_spec.read()
            spec = parse_spec(raw_spec)
            uploads: dict[str, Path] = {}
            for role, part in form.multi_items():
                if role == "spec":
                    continue
                if not isinstance(part, UploadFile):
                    raise InputProblem(
                        f"part {role!r} is a text field; send each input role as a file part.",
                        role=role,
                    )
                if role in uploads:
                    raise InputProblem(f"input role {role!r} was sent twice.", role=role)
                check_known_roles(spec, [role])
                uploads[role] = staging / f"{len(uploads)}.upload"
                await _save_upload(part, uploads[role])
            await run_in_threadpool(
                _validate_and_store, store, job_id, spec, uploads, settings.max_elements
            )
        finally:
            await form.close()
            shutil.rmtree(staging, ignore_errors=True)

        now = datetime.now(UTC).isoformat()
        job = queue.enqueue_call(
            JOB_FUNCTION,
            args=[job_id],
            job_id=job_id,
            timeout=settings.job_timeout_s,
            result_ttl=-1,
            failure_ttl=30 * 24 * 3600,
            meta={"system": spec.system, "created_at": now, "progress": 0.0},
        )
        return JSONResponse(
            _status(job).model_dump(mode="json"),
            status_code=202,
            headers={"Location": f"/v1/jobs/{job_id}"},
        )

    @app.get("/v1/jobs/{job_id}", response_model=JobStatus)
    async def get_job(job_id: str) -> JobStatus:
        return _status(_fetch(job_id))

    @app.get("/v1/jobs/{job_id}/outputs/{name}")
    async def get_output(job_id: str, name: str) -> FileResponse:
        _fetch(job_id)
        path = store.outputs_dir(job_id) / name
        if not DOWNLOADABLE.match(name) or not path.is_file():
            available = ", ".join(store.list_outputs(job_id)) or "none yet"
            raise Problem(404, f"job {job_id} has no output {name!r}; available: {available}.")
        return FileResponse(path, media_type=MEDIA_TYPES.get(path.suffix), filename=name)

    app.add_middleware(BodyLimitMiddleware, max_bytes=settings.max_upload_bytes)
    return app
