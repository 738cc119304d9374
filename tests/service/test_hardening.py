"""Hostile and careless requests (issue 14): each is refused with its exact status and
problem+json sentence, names no server path, and leaves nothing stored or queued."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import httpx
import numpy as np
import pytest
from redis import Redis

from jobqueue import job_queue
from jobqueue.embedded import EmbeddedRedis, free_port
from scenes import simulate_coded_exposure
from tests.conftest import REPO, RunningService
from tests.io import hostile_files as hostile
from tests.service.hostile_requests import api_process, npy, part, staged, stored_jobs

SPEC = json.dumps({"model": {"system": "coded_exposure"}})
CAPTURE = simulate_coded_exposure(snapshots=1, frames_per_snapshot=4, height=8, width=8)
MASK = part("mask", npy(CAPTURE["mask"]))
MEAS = part("measurements", npy(CAPTURE["measurements"]))
SECRET = b"root:x:0:0:root:/root:/bin/bash\n" * 4


def _spec(**recon) -> str:
    return json.dumps({"model": {"system": "coded_exposure"}, "recon": recon})


def _assert_problem(response: httpx.Response, status: int, detail: str | None) -> dict:
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == "application/problem+json"
    body = response.json()
    assert body["status"] == status and body["type"] == "about:blank"
    if detail is not None:
        assert body["detail"] == detail
    assert "/tmp" not in body["detail"] and str(REPO) not in body["detail"]
    return body


@pytest.fixture(scope="module")
def hostile_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("hostile")


def _file_cases(root: Path) -> dict[str, tuple[list, str]]:
    target = root / "passwd"
    target.write_bytes(SECRET)
    npz = root / "nomagic.npz"
    with zipfile.ZipFile(npz, "w") as z:
        z.writestr("measurements.npy", b"this is not an array")
    mat = root / "garbage.mat"
    mat.write_bytes(hostile.mat5_header() + bytes(range(256)) * 4)
    tiff = root / "broken.tif"
    tiff.write_bytes(b"II*\x00" + bytes(range(256)) * 8)
    files = {
        "hdf5 external storage": (
            hostile.external_storage(root / "ext.mat", target, len(SECRET)),
            "measurements: the HDF5 dataset '/measurements' keeps its data in external files; "
            "external storage is refused: store the array itself in the file.",
        ),
        "hdf5 external link": (
            hostile.external_link(root / "link.mat", root / "other.h5"),
            "measurements: the HDF5 file links 'measurements' to another file; external links "
            "are refused: store the array itself in the file.",
        ),
        "hdf5 virtual dataset": (
            hostile.virtual_dataset(root / "vds.mat", root / "other2.h5"),
            "measurements: the HDF5 dataset '/measurements' is a virtual dataset (its data lives "
            "in other files); virtual datasets are refused: store the array itself.",
        ),
        "hdf5 soft-link loop": (
            hostile.soft_link(root / "loop.mat", "/a", loop=True),
            "measurements: the HDF5 soft link '/b' loops or chains more than 8 times; store the "
            "array itself.",
        ),
        "npy declares 10^12 values": (
            hostile.lying_npy(root / "huge.npy"),
            "measurements: the .npy file declares shape [1000000, 1000000], 1000000000000 "
            "values, over the limit of 268435456; send a smaller capture or split it into jobs.",
        ),
        "npz member declares 10^12 values": (
            hostile.lying_npz(root / "huge.npz"),
            "measurements: the .npz member 'measurements' declares shape [1000000, 1000000], "
            "1000000000000 values, over the limit of 268435456; send a smaller capture or split "
            "it into jobs.",
        ),
        "hdf5 unwritten chunked 10^12": (
            hostile.unwritten_chunked(root / "chunked.mat"),
            "measurements: the HDF5 dataset '/measurements' declares shape [1000000, 1000000], "
            "1000000000000 values, over the limit of 268435456; send a smaller capture or split "
            "it into jobs.",
        ),
        "npz member without npy magic": (
            npz,
            "measurements: the .npz member 'measurements' is not a .npy array (no NumPy header).",
        ),
        "mat v5 header then garbage": (
            mat,
            "measurements: the .mat file ends inside a variable; send the complete file.",
        ),
        "broken tiff": (tiff, None),
    }
    return {
        name: ([part("measurements", path.read_bytes()), MASK], d)
        for name, (path, d) in files.items()
    }


CASE_NAMES = [
    "hdf5 external storage",
    "hdf5 external link",
    "hdf5 virtual dataset",
    "hdf5 soft-link loop",
    "npy declares 10^12 values",
    "npz member declares 10^12 values",
    "hdf5 unwritten chunked 10^12",
    "npz member without npy magic",
    "mat v5 header then garbage",
    "broken tiff",
]


@pytest.mark.parametrize("case", CASE_NAMES)
def test_hostile_files_are_422_and_nothing_is_stored(
    service: RunningService, hostile_dir: Path, case: str
) -> None:
    files, detail = _file_cases(hostile_dir)[case]
    before = stored_jobs(service.data_dir)
    queue = job_queue(Redis.from_url(service.redis_url))
    queued = set(queue.get_job_ids())
    with service.client() as client:
        response = client.post("/v1/jobs", data={"spec": _spec(prior="tv", weight=0)}, files=files)
    body = _assert_problem(response, 422, detail)
    assert body["role"] == "measurements"
    assert "root:" not in response.text
    assert stored_jobs(service.data_dir) == before
    assert set(queue.get_job_ids()) == queued
    assert staged(service.data_dir) == []


KNOWN = (
    "coded_exposure, coded_strobing, cs_lds, flexible_voxels, multi_exposure, p2c2, "
    "single_pixel, structured_light."
)
NOT_TAGS = 'tags must be a list of strings, e.g. ["run-3", "lab:a"].'
UNKNOWN_LIST = f"unknown system ['x']; known systems: {KNOWN}"
NOT_FINITE = "the JSON holds {}, which is not a finite number; send finite numbers."
SPEC_CASES = {
    "spec nested 60000 deep": ({"spec": "[" * 60000}, "spec is nested too deeply to be read."),
    "system is a list": (
        {"spec": '{"model": {"system": ["x"]}}'},
        f"unknown system ['x']; known systems: {KNOWN}",
    ),
    "max_iter of 5000 digits": (
        {"spec": _spec(max_iter="DIGITS").replace('"DIGITS"', "9" * 5000)},
        "spec holds a number with too many digits to read.",
    ),
    "tags nested 30000 deep": (
        {"spec": SPEC, "tags": "[" * 30000},
        "tags is nested too deeply to be read.",
    ),
    "tags not strings": ({"spec": SPEC, "tags": "[1, 2]"}, NOT_TAGS),
    "weight Infinity": (
        {"spec": _spec(weight="INF").replace('"INF"', "Infinity")},
        NOT_FINITE.format("Infinity"),
    ),
    "weight 1e309": (
        {"spec": _spec(weight="INF").replace('"INF"', "1e309")},
        NOT_FINITE.format("1e309"),
    ),
    "data_scale NaN": (
        {"spec": _spec(data_scale="INF").replace('"INF"', "NaN")},
        NOT_FINITE.format("NaN"),
    ),
    "time_budget_s -Infinity": (
        {"spec": _spec(time_budget_s="INF").replace('"INF"', "-Infinity")},
        NOT_FINITE.format("-Infinity"),
    ),
}


@pytest.mark.parametrize("case", sorted(SPEC_CASES))
def test_hostile_specs_and_tags_are_422(service: RunningService, case: str) -> None:
    data, detail = SPEC_CASES[case]
    before = stored_jobs(service.data_dir)
    with service.client() as client:
        response = client.post("/v1/jobs", data=data, files=[MEAS, MASK])
    _assert_problem(response, 422, detail)
    assert stored_jobs(service.data_dir) == before


def test_a_spec_part_that_is_not_utf8_is_422(service: RunningService) -> None:
    raw = b'{"model": {"system": "coded_exposure\xff"}}'
    with service.client() as client:
        as_file = client.post("/v1/jobs", files=[("spec", ("spec.json", raw)), MEAS, MASK])
        boundary = "b0undary"
        body = (
            f'--{boundary}\r\nContent-Disposition: form-data; name="spec"\r\n\r\n'.encode()
            + raw
            + f"\r\n--{boundary}--\r\n".encode()
        )
        as_field = client.post(
            "/v1/jobs",
            content=body,
            headers={"content-type": f"multipart/form-data; boundary={boundary}"},
        )
    _assert_problem(as_file, 422, "spec is not UTF-8 text; send it as UTF-8 JSON.")
    assert as_field.status_code == 422 and as_field.headers["content-type"] == (
        "application/problem+json"
    )


def test_two_spec_parts_are_refused(service: RunningService) -> None:
    with service.client() as client:
        response = client.post(
            "/v1/jobs",
            files=[("spec", (None, SPEC)), ("spec", (None, _spec(prior="tv"))), MEAS, MASK],
        )
    _assert_problem(response, 422, "the 'spec' part was sent 2 times; send it once.")


@pytest.mark.parametrize(
    ("model", "files", "result"),
    [
        (
            {"system": "single_pixel", "image_shape": [1 << 20, 1 << 20],
             "patterns_generator": {"type": "rademacher", "seed": 1}},
            [part("measurements", npy(np.ones(16)))],
            "[1048576, 1048576], 1099511627776 values",
        ),
        (
            {"system": "structured_light", "method": "ls"},
            [part("measurements", npy(np.ones((4, 8, 8), np.float32))),
             part("patterns", npy(np.ones((4, 1 << 20), np.uint8)))],
            "[1048576, 8, 8], 67108864 values",
        ),
    ],
)  # fmt: skip
def test_a_result_over_the_limit_is_refused_before_queueing(
    tmp_path: Path, redis_url: str, model: dict, files: list, result: str
) -> None:
    with api_process(tmp_path, redis_url, RECON_MAX_ELEMENTS=str(1 << 24)) as api:
        with api.client() as client:
            response = client.post("/v1/jobs", data={"spec": json.dumps({"model": model})},
                                   files=files)  # fmt: skip
        _assert_problem(
            response,
            422,
            f"the result would be {result}, over the limit of 16777216; ask for a smaller "
            "image, volume or video.",
        )
        assert stored_jobs(api.data_dir) == []


@pytest.fixture(scope="module")
def source_job(service: RunningService) -> str:
    with service.client() as client:
        response = client.post("/v1/jobs", data={"spec": _spec(prior="tv")}, files=[MEAS, MASK])
    assert response.status_code == 202, response.text
    return response.json()["id"]


REPROCESS_CASES = {
    "nested 100000 deep": ("[" * 100000, 413, "the body is over the limit of 69632 bytes."),
    "nested 60000 deep": ("[" * 60000, 422, "the body is nested too deeply to be read."),
    "20 MB": (
        '{"spec": "' + "x" * (20 << 20) + '"}',
        413,
        "the body is over the limit of 69632 bytes.",
    ),
    "tags null": (f'{{"spec": {SPEC}, "tags": null}}', 422, NOT_TAGS),
    "tags 5": (f'{{"spec": {SPEC}, "tags": 5}}', 422, NOT_TAGS),
    "system is a list": ('{"spec": {"model": {"system": ["x"]}}}', 422, UNKNOWN_LIST),
    "weight Infinity": (
        '{"spec": {"model": {"system": "coded_exposure"}, "recon": {"weight": Infinity}}}',
        422,
        NOT_FINITE.format("Infinity"),
    ),
}


@pytest.mark.parametrize("case", sorted(REPROCESS_CASES))
def test_hostile_reprocess_bodies(service: RunningService, source_job: str, case: str) -> None:
    body, status, detail = REPROCESS_CASES[case]
    before = stored_jobs(service.data_dir)
    with service.client() as client:
        response = client.post(
            f"/v1/jobs/{source_job}/reprocess",
            content=body.encode(),
            headers={"content-type": "application/json"},
        )
    _assert_problem(response, status, detail)
    assert stored_jobs(service.data_dir) == before


def test_range_errors_are_problem_json(service: RunningService, source_job: str) -> None:
    with service.client() as client:
        deadline = time.monotonic() + 120
        while client.get(f"/v1/jobs/{source_job}").json()["state"] != "COMPLETE":
            assert time.monotonic() < deadline
            time.sleep(0.2)
        url = f"/v1/jobs/{source_job}/outputs/result.npy"
        size = len(client.get(url).content)
        malformed = client.get(url, headers={"Range": "bytes=abc"})
        past_end = client.get(url, headers={"Range": f"bytes={size + 10}-"})
        fine = client.get(url, headers={"Range": "bytes=0-9"})
    body = _assert_problem(malformed, 400, None)
    assert body["detail"].startswith("the Range header 'bytes=abc' is malformed")
    _assert_problem(
        past_end, 416, f"the Range header asks for bytes past the end of the {size}-byte file."
    )
    assert past_end.headers["content-range"] == f"bytes */{size}"
    assert fine.status_code == 206 and len(fine.content) == 10


def test_no_trailing_slash_redirect_echoes_the_host(service: RunningService) -> None:
    with service.client() as client:
        response = client.get("/v1/jobs/", headers={"Host": "evil.example"})
    assert "location" not in response.headers
    _assert_problem(response, 404, "there is nothing at /v1/jobs/; see /docs for the API.")


def test_concurrent_posts_with_one_idempotency_key_make_one_job(service: RunningService) -> None:
    before = set(stored_jobs(service.data_dir))
    key = f"race-{time.time_ns()}"
    replies: list[httpx.Response] = []
    start = threading.Barrier(20)

    def post() -> None:
        with service.client() as client:
            start.wait()
            replies.append(
                client.post(
                    "/v1/jobs",
                    data={"spec": _spec(prior="tv")},
                    files=[MEAS, MASK],
                    headers={"Idempotency-Key": key},
                )
            )

    threads = [threading.Thread(target=post) for _ in range(20)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert len(replies) == 20
    assert sorted({r.status_code for r in replies}) in ([200, 202], [202])
    assert [r.status_code for r in replies].count(202) == 1
    ids = {r.json()["id"] for r in replies}
    assert len(ids) == 1
    assert set(stored_jobs(service.data_dir)) - before == ids


def test_redis_down_or_frozen_is_503_and_nothing_is_stored(tmp_path: Path) -> None:
    redis = EmbeddedRedis(tmp_path / "redis").start()
    port = redis.port
    try:
        with api_process(tmp_path, redis.url) as api, api.client(timeout=30) as client:
            redis.stop()
            down = client.post("/v1/jobs", data={"spec": SPEC}, files=[MEAS, MASK])
            health = client.get("/v1/healthz")
            redis = EmbeddedRedis(tmp_path / "redis", port=port).start()
            os.kill(redis.process.pid, signal.SIGSTOP)
            try:
                t0 = time.monotonic()
                frozen = client.post("/v1/jobs", data={"spec": SPEC}, files=[MEAS, MASK])
                frozen_s = time.monotonic() - t0
            finally:
                os.kill(redis.process.pid, signal.SIGCONT)
            back = client.post("/v1/jobs", data={"spec": SPEC}, files=[MEAS, MASK])
            stored = stored_jobs(api.data_dir)
        log = api.log.read_text()
    finally:
        redis.stop()
    sentence = (
        "the job queue (Redis) is unavailable; nothing was queued. Try again in a few seconds."
    )
    for response in (down, health, frozen):
        _assert_problem(response, 503, sentence)
        assert response.headers["retry-after"] == "5"
    assert frozen_s < 25  # socket timeouts bound it (5 s a call); generous for a busy machine
    assert back.status_code == 202
    assert stored == [back.json()["id"]]  # the refused ones left nothing behind
    assert "Traceback" not in log


def test_a_stored_job_redis_does_not_hold_is_queued_by_the_sweeper(tmp_path: Path) -> None:
    from api_schemas import parse_spec
    from recon_io.store import JobStore

    with EmbeddedRedis(tmp_path / "redis") as redis:
        store = JobStore(tmp_path / "store")
        job_id = store.new_id()
        arrays = {"measurements": CAPTURE["measurements"], "mask": CAPTURE["mask"]}
        record = {"owner": "anonymous", "tags": [], "system": "coded_exposure",
                  "created_at": "2026-01-01T00:00:00+00:00"}  # fmt: skip
        with api_process(tmp_path, redis.url, RECON_RECONCILE_EVERY_S="1"):
            # stored while the API runs, as if a submission crashed between store and queue
            store.save_job(job_id, parse_spec(SPEC), arrays, record)
            queue = job_queue(Redis.from_url(redis.url))
            deadline = time.monotonic() + 30
            while job_id not in queue.get_job_ids():
                assert time.monotonic() < deadline, "the sweeper did not queue the stored job"
                time.sleep(0.2)


def test_a_full_disk_during_an_upload_is_507_and_nothing_is_left(
    tmp_path: Path, redis_url: str
) -> None:
    big = part("measurements", npy(np.zeros((64, 64, 128), np.float32)))  # 2 MiB
    # writes past 1 MB fail (EFBIG; Python ignores SIGXFSZ), as on a full disk
    with api_process(tmp_path, redis_url, prefix=("prlimit", "--fsize=1000000")) as api:
        with api.client() as client:
            response = client.post("/v1/jobs", data={"spec": SPEC}, files=[big, MASK])
        log = api.log.read_text()
        _assert_problem(
            response,
            507,
            "the server ran out of disk space while storing the capture; nothing was stored. "
            "Try again later or send a smaller capture.",
        )
        assert stored_jobs(api.data_dir) == [] and staged(api.data_dir) == []
    assert "Traceback" not in log


def test_a_client_that_disconnects_mid_upload_leaves_no_traceback(
    tmp_path: Path, redis_url: str
) -> None:
    with api_process(tmp_path, redis_url) as api:
        port = int(api.url.rsplit(":", 1)[1])
        head = (
            "POST /v1/jobs HTTP/1.1\r\nHost: 127.0.0.1\r\n"
            "Content-Type: multipart/form-data; boundary=xyz\r\nContent-Length: 1000000\r\n\r\n"
            '--xyz\r\nContent-Disposition: form-data; name="measurements"; filename="m"\r\n\r\n'
        )
        for _ in range(3):
            with socket.create_connection(("127.0.0.1", port)) as sock:
                sock.sendall(head.encode() + b"\0" * 50000)
        time.sleep(1.0)
        with api.client() as client:
            assert client.get("/v1/healthz").status_code == 200
        log = api.log.read_text()
        assert stored_jobs(api.data_dir) == [] and staged(api.data_dir) == []
    assert "Traceback" not in log and "Exception in ASGI application" not in log


def _descendants(pid: int) -> set[int]:
    found, todo = set(), [pid]
    while todo:
        current = todo.pop()
        for task in Path(f"/proc/{current}/task").glob("*"):
            children = (
                (task / "children").read_text().split() if (task / "children").exists() else []
            )
            for child in map(int, children):
                if child not in found:
                    found.add(child)
                    todo.append(child)
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


def test_sigterm_stops_recon_serve_and_everything_it_started(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "REDIS_URL"}
    port = free_port()
    serve = subprocess.Popen(
        [sys.executable, "-m", "recon_cli.main", "serve", "--port", str(port),
         "--data-dir", str(tmp_path / "data")],
        env=env, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                if httpx.get(f"http://127.0.0.1:{port}/v1/healthz", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            assert serve.poll() is None and time.monotonic() < deadline
            time.sleep(0.2)
        children = _descendants(serve.pid)
        assert len(children) >= 2  # the private redis-server and a worker
        serve.send_signal(signal.SIGTERM)
        assert serve.wait(timeout=60) == 128 + signal.SIGTERM
        deadline = time.monotonic() + 20
        while any(_alive(pid) for pid in children) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not [pid for pid in children if _alive(pid)]
    finally:
        if serve.poll() is None:
            serve.kill()


def test_a_photodiode_series_writes_every_output(service: RunningService) -> None:
    """coded_strobing with (M,) measurements: a 1-D result, its TIFF one row, its preview a
    plot of the series."""
    from scenes.coded_strobing import simulate_coded_strobing

    capture = simulate_coded_strobing(frames=20, slots_per_frame=8, height=1, width=1)
    spec = {
        "model": {
            "system": "coded_strobing",
            "slots_per_frame": 8,
            "slot_seconds": 1 / 2000,
            "period_seconds": 1 / 97.3,
        }
    }
    files = [
        part("measurements", npy(capture["measurements"].reshape(-1))),
        part("code", npy(capture["code"])),
    ]
    with service.client() as client:
        response = client.post("/v1/jobs", data={"spec": json.dumps(spec)}, files=files)
        assert response.status_code == 202, response.text
        job_id = response.json()["id"]
        deadline = time.monotonic() + 180
        while (status := client.get(f"/v1/jobs/{job_id}").json())["state"] in (
            "QUEUED",
            "INITIALIZING",
            "RUNNING",
        ):
            assert time.monotonic() < deadline
            time.sleep(0.2)
        assert status["state"] == "COMPLETE", status
        assert status["outputs"] == [
            "one_period.npy",
            "preview.png",
            "report.json",
            "result.npy",
            "result.tif",
        ]
        preview = client.get(f"/v1/jobs/{job_id}/outputs/preview.png").content
    assert preview.startswith(b"\x89PNG")


def test_bombs_leave_the_api_memory_alone(
    tmp_path: Path, redis_url: str, hostile_dir: Path
) -> None:
    """Half a megabyte each, 2^29 zero bytes inside: refused from their headers; the API
    process's peak resident memory (VmHWM) does not grow by the 512 MiB they hold."""
    bombs = {
        "npz": hostile.npz_bomb(hostile_dir / "bomb.npz"),
        "hdf5": hostile.hdf5_bomb(hostile_dir / "bomb.mat"),
        "mat5": hostile.mat5_bomb(hostile_dir / "bomb5.mat"),
    }
    with api_process(tmp_path, redis_url) as api, api.client() as client:
        client.post("/v1/jobs", data={"spec": SPEC}, files=[MEAS, MASK])  # warm every import
        for kind, path in bombs.items():
            before = api.peak_rss_mb()
            response = client.post(
                "/v1/jobs",
                data={"spec": SPEC},
                files=[part("measurements", path.read_bytes()), MASK],
            )
            body = _assert_problem(response, 422, None)
            assert "536870912 values, over the limit of 268435456" in body["detail"], kind
            grown = api.peak_rss_mb() - before
            print(f"{kind} bomb: API peak RSS grew {grown:.1f} MB")
            assert grown < 64, (kind, grown)
