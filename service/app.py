"""FastAPI app: submit a capture, poll its job, download its outputs."""

from __future__ import annotations

import asyncio
import errno
import json
import re
import shutil
import threading
import time
from contextlib import asynccontextmanager
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from redis.exceptions import RedisError
from rq.exceptions import NoSuchJobError
from rq.job import Job
from rq.serializers import JSONSerializer
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import UploadFile
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.requests import ClientDisconnect
from starlette.responses import MalformedRangeHeader, RangeNotSatisfiable, Response

from api_schemas import (
    TERMINAL_STATES,
    InputProblem,
    JobList,
    JobSpec,
    JobState,
    JobStatus,
    load_json,
    parse_spec,
)
from api_schemas.inputs import check_inputs, check_known_roles, check_result_size
from api_schemas.spec import SYSTEMS, system_roles
from jobqueue import connect, job_queue, job_status
from jobqueue.connection import (
    GPU_QUEUE_NAME,
    JOB_FUNCTION,
    QUEUE_NAME,
    cancel_key,
    finish_key,
    gpu_workers,
    live_preview_key,
)
from jobqueue.job_index import JobIndex
from jobqueue.reaper import Sweeper, settle_if_abandoned
from recon_io.stores import open_store
from service.auth import ANONYMOUS, check_rate, load_keys, owner_of
from service.limits import BodyLimitMiddleware, BodyTooLarge
from service.listing import MAX_PAGE, after_token, decode_token, encode_token, newest_first
from service.metrics import ServiceMetrics
from service.problems import Problem, problem_response
from service.settings import Settings
from service.submission import (
    IDEMPOTENCY_TTL_S,
    REPROCESS_BODY,
    SUBMIT_BODY,
    check_tags,
    fingerprint,
    new_record,
    now,
    parse_tags,
    save_upload,
    validate_uploads,
)

# Output names are made by the workers, never by a client; this pattern admits only those.
DOWNLOADABLE = re.compile(r"^[a-z][a-z0-9_]*\.(npy|tif|png|gif|json)$")
MEDIA_TYPES = {
    ".npy": "application/octet-stream",
    ".tif": "image/tiff",
    ".png": "image/png",
    ".gif": "image/gif",
    ".json": "application/json",
}
# the dashboard: plain files shipped in the package, nothing fetched from elsewhere
STATIC_DIR = Path(__file__).parent / "static"
PAGE_HEADERS = {
    "Content-Security-Policy": "default-src 'self'; img-src 'self' blob:; "
    "object-src 'none'; base-uri 'none'; frame-ancestors 'none'",
    "X-Content-Type-Options": "nosniff",
    "Cache-Control": "no-cache",
}
PROMETHEUS_TEXT = "text/plain; version=0.0.4; charset=utf-8"
# errors of a disk that is full (or a file-size limit): the server's fault, 507
DISK_FULL = {errno.ENOSPC, errno.EFBIG, errno.EDQUOT}
REDIS_RETRY_AFTER_S = 5
IDEMPOTENCY_WAIT_S = 30.0
RECONCILE_MIN_AGE_S = 30.0


def _storage_problem(exc: OSError) -> Problem:
    if exc.errno in DISK_FULL:
        return Problem(
            507,
            "the server ran out of disk space while storing the capture; nothing was stored. "
            "Try again later or send a smaller capture.",
        )
    return Problem(
        503,
        "the server could not store the capture; nothing was stored. Try again shortly.",
        headers={"Retry-After": str(REDIS_RETRY_AFTER_S)},
    )


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    store = open_store(settings.data_dir, settings.store_url, settings.store_options)
    # bounded: with Redis down or frozen a request answers 503 within seconds, never hangs
    redis = connect(settings.redis_url, socket_timeout=5, socket_connect_timeout=5)
    queue = job_queue(redis)
    gpu_queue = job_queue(redis, GPU_QUEUE_NAME)
    keys = load_keys(settings.api_keys_file)
    index = JobIndex(redis)
    save_final = index.final_saver(store.save_final)
    metrics = ServiceMetrics(redis, index, [queue, gpu_queue], list(SYSTEMS))

    def _final_state(job_id: str) -> str | None:
        return (store.load_final(job_id) or {}).get("state")

    def _rebuild_index() -> None:
        try:
            index.try_rebuild(store.records, _final_state)
        except RedisError:
            pass  # Redis is away: listing reads the store until a restart rebuilds the index

    @asynccontextmanager
    async def lifespan(_app: FastAPI):
        # the index is rebuilt from the store (the source of truth) beside serving; until it is
        # ready, listing reads the store
        threading.Thread(target=_rebuild_index, name="recon-index", daemon=True).start()
        sweeper = Sweeper(
            redis,
            [QUEUE_NAME, GPU_QUEUE_NAME],
            save_final,
            every_s=settings.sweep_every_s,
            reconcile=lambda: _reconcile(min_age_s=RECONCILE_MIN_AGE_S),
            reconcile_every_s=settings.reconcile_every_s,
        ).start()
        try:
            yield
        finally:
            sweeper.close()

    # no trailing-slash redirects: their Location echoes the client's Host header
    app = FastAPI(title="recon", version="0.2.0", lifespan=lifespan, redirect_slashes=False)

    @app.exception_handler(Problem)
    async def _problem(request: Request, exc: Problem) -> JSONResponse:
        return problem_response(
            exc.status, exc.detail, request.url.path, headers=exc.headers, **exc.extensions
        )

    @app.exception_handler(InputProblem)
    async def _input_problem(request: Request, exc: InputProblem) -> JSONResponse:
        return problem_response(422, exc.detail, request.url.path, role=exc.role)

    @app.exception_handler(RedisError)
    async def _redis_down(request: Request, exc: RedisError) -> JSONResponse:
        return problem_response(
            503,
            "the job queue (Redis) is unavailable; nothing was queued. Try again in a few seconds.",
            request.url.path,
            headers={"Retry-After": str(REDIS_RETRY_AFTER_S)},
        )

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

    def _owner(request: Request) -> str:
        owner = owner_of(request.headers.get("authorization"), keys)
        check_rate(redis, owner, settings.rate_limit_per_minute)
        return owner

    def _record(job_id: str, owner: str) -> dict:
        """The job's record if this owner may see it; any other job is simply not there."""
        record = store.load_record(job_id) if store.valid_id(job_id) else None
        if record is None or record.get("owner", ANONYMOUS) != owner:
            raise Problem(404, f"there is no job {job_id!r}.")
        return record

    def _job(job_id: str) -> Job | None:
        try:
            return Job.fetch(job_id, connection=redis, serializer=JSONSerializer)
        except NoSuchJobError:
            return None

    def _status(record: dict, job: Job | None = None, fetched: bool = False) -> JobStatus:
        """fetched: `job` is what Redis held (None: nothing), so it is not fetched again."""
        job_id = record["id"]
        job = job if job is not None or fetched else _job(job_id)
        if job is not None and settle_if_abandoned(redis, job, save_final):
            job = _job(job_id)
        if job is not None:
            status = job_status(job, store.list_outputs(job_id))
        else:  # Redis lost it: the store's record and final state still say what happened
            final = store.load_final(job_id) or {}
            state = JobState(final.get("state", JobState.QUEUED))
            status = JobStatus(
                id=job_id,
                system=record.get("system", "unknown"),
                state=state,
                progress=1.0 if state == JobState.COMPLETE else 0.0,
                outputs=store.list_outputs(job_id) if state == JobState.COMPLETE else [],
                created_at=record.get("created_at", ""),
                updated_at=final.get("updated_at"),
            )
        status.tags = record.get("tags", [])
        status.parent = record.get("parent")
        return status

    def _check_space() -> None:
        free = shutil.disk_usage(store.root).free
        if free < settings.min_free_bytes:
            raise Problem(
                507,
                f"the artifact store has {free >> 20} MiB free, under the "
                f"{settings.min_free_bytes >> 20} MiB it keeps in reserve; nothing was stored. "
                "Free space (or fetch and delete old jobs) and submit again.",
            )

    def _check_device(spec: JobSpec) -> None:
        if spec.recon.device == "gpu" and gpu_workers(redis) == 0:
            raise Problem(
                422,
                "recon.device is 'gpu' but no worker with a GPU serves this deployment; leave "
                "recon.device out (or 'any') to run on a CPU worker.",
            )

    def _enqueue(job_id: str, spec: JobSpec, created_at: str) -> Job:
        target = gpu_queue if spec.recon.device == "gpu" else queue
        return target.enqueue_call(
            JOB_FUNCTION,
            args=[job_id],
            job_id=job_id,
            timeout=settings.job_timeout_s,
            result_ttl=-1,
            failure_ttl=30 * 24 * 3600,
            meta={"system": spec.system, "created_at": created_at, "progress": 0.0},
        )

    def _accepted(record: dict, job: Job | None, status_code: int = 202, **headers) -> JSONResponse:
        return JSONResponse(
            _status(record, job).model_dump(mode="json"),
            status_code=status_code,
            headers={"Location": f"/v1/jobs/{record['id']}", **headers},
        )

    def _reconcile(min_age_s: float = 0.0) -> int:
        """A stored job that never finished and that Redis does not hold is queued (again).
        min_age_s: leave younger jobs alone, their submission may still be queueing them."""
        requeued = 0
        cutoff = datetime.now(UTC) - timedelta(seconds=min_age_s)
        for record in store.records():
            created = record.get("created_at")
            if min_age_s and created and datetime.fromisoformat(created) > cutoff:
                continue
            if store.load_final(record["id"]) is None and _job(record["id"]) is None:
                spec = parse_spec(store.load_spec(record["id"]))
                index.requeued(record)
                _enqueue(record["id"], spec, record.get("created_at", now()))
                requeued += 1
        return requeued

    def _single(form, name: str):
        values = form.getlist(name)
        if len(values) > 1:
            raise InputProblem(f"the {name!r} part was sent {len(values)} times; send it once.")
        return values[0] if values else None

    async def _spec_part(form) -> bytes | str:
        raw_spec = _single(form, "spec")
        if raw_spec is None:
            raise InputProblem(
                "the 'spec' part is missing; send the job spec JSON as a form field named 'spec'."
            )
        if isinstance(raw_spec, UploadFile):
            raw_spec = await raw_spec.read(settings.max_spec_bytes + 1)
        if len(raw_spec) > settings.max_spec_bytes:
            raise Problem(413, f"the spec is over the limit of {settings.max_spec_bytes} bytes.")
        return raw_spec

    async def _claim(slot: str, job_id: str, request_print: str) -> dict | None:
        """Own the Idempotency-Key (None), or the record of the job it already names. A request
        that finds the key claimed but its job not yet stored waits for it: answering with a
        second job would break the key's promise."""
        claim = json.dumps({"job": job_id, "fingerprint": request_print})
        deadline = time.monotonic() + IDEMPOTENCY_WAIT_S
        while True:
            if redis.set(slot, claim, nx=True, ex=IDEMPOTENCY_TTL_S):
                return None
            first = json.loads(redis.get(slot) or "{}")
            if first:
                if first.get("fingerprint") != request_print:
                    raise Problem(
                        422,
                        "this Idempotency-Key was used with a different request (spec, tags "
                        "or inputs); use a new key for a new job.",
                    )
                record = store.load_record(first["job"])
                if record is not None:
                    return record
            if time.monotonic() > deadline:
                raise Problem(
                    503,
                    "an earlier request with this Idempotency-Key is still being stored; "
                    "send it again in a few seconds.",
                    headers={"Retry-After": str(REDIS_RETRY_AFTER_S)},
                )
            await asyncio.sleep(0.05)

    def _release(slot: str, job_id: str) -> None:
        try:
            if json.loads(redis.get(slot) or "{}").get("job") == job_id:
                redis.delete(slot)
        except RedisError:
            pass  # the claim lapses with its TTL

    def _enqueue_or_forget(record: dict, spec: JobSpec) -> Job:
        """Index and queue a stored job (its record); if Redis fails now, remove what was
        stored, so a 503 means nothing is left (the client retries) and no stored job waits
        for a queue (an index entry left behind names no record and is skipped)."""
        job_id = record["id"]
        try:
            index.add(record)
            return _enqueue(job_id, spec, record["created_at"])
        except RedisError:
            store.delete_job(job_id)
            raise

    app.state.requeued_at_start = _reconcile()

    @app.get("/", include_in_schema=False)
    async def dashboard() -> FileResponse:
        return FileResponse(STATIC_DIR / "index.html", headers=PAGE_HEADERS)

    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")

    @app.middleware("http")
    async def _count_responses(request: Request, call_next):
        response = await call_next(request)
        metrics.responses.labels(f"{response.status_code // 100}xx").inc()
        return response

    @app.get("/metrics", include_in_schema=False)
    async def prometheus_metrics() -> Response:
        body = await run_in_threadpool(metrics.render)
        return Response(body, media_type=PROMETHEUS_TEXT)

    @app.get("/v1/schema")
    async def schema() -> dict:
        """JSON Schema of the job spec."""
        return JobSpec.model_json_schema()

    @app.get("/v1/systems")
    async def systems() -> dict:
        """Per system, its input roles (required and optional) and each role's canonical axes."""
        return {name: system_roles(model) for name, model in SYSTEMS.items()}

    @app.get("/v1/healthz")
    async def healthz() -> dict:
        redis.ping()
        return {"status": "ok"}

    @app.post("/v1/jobs", status_code=202, response_model=JobStatus, openapi_extra=SUBMIT_BODY)
    async def submit(request: Request) -> JSONResponse:
        owner = _owner(request)
        idempotency_key = request.headers.get("idempotency-key")
        if idempotency_key is not None and not 1 <= len(idempotency_key) <= 255:
            raise Problem(422, "Idempotency-Key must be 1 to 255 characters.")
        length = request.headers.get("content-length")
        if length is not None and length.isdigit() and int(length) > settings.max_upload_bytes:
            raise BodyTooLarge(settings.max_upload_bytes)
        _check_space()
        content_type = request.headers.get("content-type", "")
        if not content_type.startswith("multipart/form-data"):
            raise Problem(
                422,
                "send the capture as multipart/form-data: a 'spec' part (JSON) and one file part "
                "per input role.",
            )
        try:
            form = await request.form(max_files=32, max_fields=8, max_part_size=1 << 20)
        except ClientDisconnect:
            return Response(status_code=400)  # the client is gone; nothing to tell it
        except OSError as exc:  # spooling the upload to disk failed
            raise _storage_problem(exc) from None
        job_id = store.new_id()
        staging = store.staging_dir(job_id)
        claimed: str | None = None
        try:
            spec = parse_spec(await _spec_part(form))
            _check_device(spec)
            raw_tags = _single(form, "tags")
            tags = parse_tags(raw_tags if isinstance(raw_tags, str) else None)
            uploads: dict[str, Path] = {}
            digests: dict[str, str] = {}
            for role, part in form.multi_items():
                if role in ("spec", "tags"):
                    continue
                if not isinstance(part, UploadFile):
                    raise InputProblem(
                        f"part {role!r} is a text field; send each input role as a file part.",
                        role=role,
                    )
                if role in uploads:
                    raise InputProblem(f"input role {role!r} was sent twice.", role=role)
                check_known_roles(spec, [role])
                uploads[role] = staging / f"{len(uploads)}.upload"  # never the client's name
                try:
                    digests[role] = await save_upload(part, uploads[role])
                except OSError as exc:
                    raise _storage_problem(exc) from None
                metrics.upload_bytes.inc(uploads[role].stat().st_size)
            _check_space()  # again, with the uploads on disk
            arrays = await run_in_threadpool(validate_uploads, spec, uploads, settings.max_elements)
            if idempotency_key is not None:
                slot = f"recon:idempotency:{owner}:{idempotency_key}"
                request_print = fingerprint(spec, tags, digests)
                first = await _claim(slot, job_id, request_print)
                if first is not None:
                    return _accepted(first, None, 200, **{"Idempotent-Replayed": "true"})
                claimed = slot
            record = new_record(owner, tags, spec, digests)
            try:
                await run_in_threadpool(store.save_job, job_id, spec, arrays, record)
            except OSError as exc:
                raise _storage_problem(exc) from None
            job = _enqueue_or_forget({"id": job_id, **record}, spec)
            claimed = None  # the job exists: the key now names it for good
        finally:
            await form.close()
            shutil.rmtree(staging, ignore_errors=True)
            if claimed is not None:  # this request failed: a retry under the key may go on
                _release(claimed, job_id)
        return _accepted(store.load_record(job_id), job)

    @app.get("/v1/jobs", response_model=JobList)
    async def list_jobs(
        request: Request,
        state: JobState | None = None,
        system: str | None = None,
        tag: str | None = None,
        limit: int = 50,
        page_token: str | None = None,
    ) -> JobList:
        """Your jobs, newest first; filter by state, system and tag; page with page_token."""
        owner = _owner(request)
        if not 1 <= limit <= MAX_PAGE:
            raise Problem(422, f"limit must be 1 to {MAX_PAGE}; got {limit}.")
        before = decode_token(page_token) if page_token is not None else None
        if index.ready():  # one page of ids from Redis, each confirmed against its record
            ids = index.newest_first(owner, system, tag, state and state.value, before)
            records = (r for r in map(store.load_record, ids) if r is not None)
        else:  # the index is being rebuilt: read every record, as before it existed
            records = after_token(
                [
                    r
                    for r in newest_first(store.records())
                    if r.get("owner", ANONYMOUS) == owner
                    and (system is None or r.get("system") == system)
                    and (tag is None or tag in r.get("tags", []))
                ],
                page_token,
            )
        page, token = [], None
        for record, job in _with_jobs(records, limit + 1):
            status = _status(record, job, fetched=True)
            if state is not None and status.state != state:
                continue
            if len(page) == limit:
                token = encode_token(page[-1][0])
                break
            page.append((record, status))
        return JobList(jobs=[s for _, s in page], next_page_token=token)

    def _with_jobs(records, chunk: int):
        """(record, its RQ job or None), the jobs fetched `chunk` at a time in one round trip."""
        batch: list[dict] = []
        for record in records:
            batch.append(record)
            if len(batch) == chunk:
                yield from _fetched(batch)
                batch = []
        yield from _fetched(batch)

    def _fetched(batch: list[dict]):
        if not batch:
            return []
        ids = [r["id"] for r in batch]
        return zip(
            batch, Job.fetch_many(ids, connection=redis, serializer=JSONSerializer), strict=True
        )

    @app.get("/v1/jobs/{job_id}", response_model=JobStatus)
    async def get_job(request: Request, job_id: str) -> JobStatus:
        return _status(_record(job_id, _owner(request)))

    @app.post("/v1/jobs/{job_id}/cancel", status_code=202, response_model=JobStatus)
    async def cancel(request: Request, job_id: str) -> JSONResponse:
        """A queued job is taken off the queue; a running one stops at its next solver check."""
        record = _record(job_id, _owner(request))
        job = _job(job_id)
        status = _status(record, job)
        if status.state in TERMINAL_STATES:
            raise Problem(409, f"job {job_id} is already {status.state.value}; nothing to cancel.")
        if job is not None and status.state == JobState.QUEUED:
            job.cancel()
            job.meta.update(error_state=JobState.CANCELED.value, updated_at=now())
            job.save_meta()
            save_final(job_id, JobState.CANCELED.value)
        else:
            redis.set(cancel_key(job_id), "1", ex=7 * 24 * 3600)
            if job is not None:
                job.meta["cancel_requested"] = True
                job.save_meta()
        return _accepted(record, None)

    @app.post("/v1/jobs/{job_id}/finish", status_code=202, response_model=JobStatus)
    async def finish(request: Request, job_id: str) -> JSONResponse:
        """A running job stops at its next solver check and writes its outputs from the
        iterate it has reached (its report says finished_early)."""
        record = _record(job_id, _owner(request))
        job = _job(job_id)
        status = _status(record, job)
        if status.state in TERMINAL_STATES:
            raise Problem(409, f"job {job_id} is already {status.state.value}; nothing to finish.")
        if status.state == JobState.QUEUED or job is None:
            raise Problem(
                409,
                f"job {job_id} is queued and has no iterate yet; cancel it, or finish it once "
                "it runs.",
            )
        if status.state == JobState.CANCELING:
            raise Problem(409, f"job {job_id} is being canceled; it will write no outputs.")
        redis.set(finish_key(job_id), "1", ex=7 * 24 * 3600)
        return _accepted(record, None)

    @app.get("/v1/jobs/{job_id}/live.png")
    async def live_preview(request: Request, job_id: str) -> Response:
        """The running job's latest preview of its current iterate."""
        _record(job_id, _owner(request))
        png = redis.get(live_preview_key(job_id))
        if png is None:
            raise Problem(
                404,
                f"job {job_id} has no live preview: it is not running, or its solver has not "
                "shown an iterate yet.",
            )
        return Response(png, media_type="image/png", headers={"Cache-Control": "no-store"})

    @app.get("/v1/jobs/{job_id}/spec")
    async def job_spec(request: Request, job_id: str) -> dict:
        """The job's spec as run, every default filled in (what reprocess starts from)."""
        _record(job_id, _owner(request))
        return parse_spec(store.load_spec(job_id)).model_dump(mode="json")

    @app.post(
        "/v1/jobs/{job_id}/reprocess",
        status_code=202,
        response_model=JobStatus,
        openapi_extra=REPROCESS_BODY,
    )
    async def reprocess(request: Request, job_id: str) -> JSONResponse:
        """A new job on this job's stored inputs: body {"spec": {...}, "tags": [...]}."""
        owner = _owner(request)
        source = _record(job_id, owner)
        body = load_json(await _capped_body(request), "the body")
        if not isinstance(body, dict) or "spec" not in body:
            raise Problem(422, 'the body needs a "spec": the new job spec.')
        spec = _with_stored_layout(parse_spec(body["spec"]), body["spec"], job_id)
        _check_device(spec)
        tags = check_tags(body["tags"]) if "tags" in body else source.get("tags", [])
        paths = store.input_paths(job_id)

        def _check() -> None:
            arrays = {role: np.load(path, mmap_mode="r") for role, path in paths.items()}
            check_result_size(check_inputs(spec, arrays), settings.max_elements)

        await run_in_threadpool(_check)
        _check_space()
        new_id = store.new_id()
        record = new_record(owner, tags, spec, source.get("inputs_sha256", {}), parent=job_id)
        try:
            await run_in_threadpool(store.save_job, new_id, spec, None, record, job_id)
        except OSError as exc:
            store.delete_job(new_id)
            raise _storage_problem(exc) from None
        job = _enqueue_or_forget({"id": new_id, **record}, spec)
        return _accepted(store.load_record(new_id), job)

    def _with_stored_layout(spec: JobSpec, raw: dict, job_id: str) -> JobSpec:
        """The stored inputs were read with the first job's `inputs` (key, axes) and are kept
        in canonical order: a reprocess says the same layout or none (then it inherits it)."""
        stored = parse_spec(store.load_spec(job_id)).inputs
        if "inputs" not in raw:
            return spec.model_copy(update={"inputs": stored})
        if spec.inputs != stored:
            raise InputProblem(
                f"spec.inputs differs from job {job_id}'s; its stored inputs were read with "
                "that job's keys and axis orders and are kept in canonical order, so a "
                "reprocess leaves inputs out (it is inherited) or repeats it."
            )
        return spec

    async def _capped_body(request: Request) -> bytes:
        """The body, read only up to the spec limit (a 20 MB body is cut off, not parsed)."""
        limit = settings.max_spec_bytes + 4096  # the spec plus room for its tags
        body = bytearray()
        try:
            async for chunk in request.stream():
                body += chunk
                if len(body) > limit:
                    raise Problem(413, f"the body is over the limit of {limit} bytes.")
        except ClientDisconnect:
            raise Problem(400, "the request body ended early.") from None
        if not body:
            raise Problem(422, 'send a JSON body {"spec": {...}} (and optionally "tags": [...]).')
        return bytes(body)

    @app.get("/v1/jobs/{job_id}/outputs/{name}")
    async def get_output(request: Request, job_id: str, name: str) -> FileResponse:
        _record(job_id, _owner(request))
        path = store.output_file(job_id, name) if DOWNLOADABLE.match(name) else None
        if path is None:
            available = ", ".join(store.list_outputs(job_id)) or "none yet"
            raise Problem(404, f"job {job_id} has no output {name!r}; available: {available}.")
        _check_range(request.headers.get("range"), path.stat().st_size)
        return FileResponse(path, media_type=MEDIA_TYPES.get(path.suffix), filename=name)

    def _check_range(http_range: str | None, size: int) -> None:
        """Starlette answers a bad Range in plain text; answer it as every other error."""
        if http_range is None:
            return
        try:
            FileResponse._parse_range_header(http_range, size)
        except MalformedRangeHeader as exc:
            raise Problem(
                400,
                f"the Range header {http_range[:80]!r} is malformed ({exc.content}); send "
                "bytes=START-END.",
            ) from None
        except RangeNotSatisfiable:
            raise Problem(
                416,
                f"the Range header asks for bytes past the end of the {size}-byte file.",
                headers={"Content-Range": f"bytes */{size}"},
            ) from None

    app.add_middleware(BodyLimitMiddleware, max_bytes=settings.max_upload_bytes)
    return app
