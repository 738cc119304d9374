"""Bad input is refused with 422 and one problem+json sentence, before anything is queued."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from redis import Redis

from api_schemas import SYSTEMS
from jobqueue import job_queue
from scenes import simulate_coded_exposure
from tests.conftest import RunningService

SPEC = json.dumps({"model": {"system": "coded_exposure"}})
STROBING_SPEC = json.dumps(
    {
        "model": {
            "system": "coded_strobing",
            "slots_per_frame": 4,
            "slot_seconds": 0.001,
            "period_seconds": 0.005,
        }
    }
)
CAPTURE = simulate_coded_exposure(snapshots=1, frames_per_snapshot=4, height=8, width=8)
LIGHT_SPEC = json.dumps({"model": {"system": "structured_light", "method": "cs_both"}})
LIGHT_MEAS = np.ones((4, 8, 8))


def _npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def _part(role: str, content: bytes) -> tuple:
    return (role, (f"{role}.bin", content, "application/octet-stream"))


def _nan_measurements() -> np.ndarray:
    meas = CAPTURE["measurements"].copy()
    meas[0, 2, 5] = np.nan
    return meas


def _mat(**arrays: np.ndarray) -> bytes:
    from scipy.io import savemat

    buf = io.BytesIO()
    savemat(buf, arrays)
    return buf.getvalue()


LAB_MAT = _mat(meas=np.moveaxis(CAPTURE["measurements"], 0, -1), mask=CAPTURE["mask"])
GOOD_MASK = _part("mask", _npy(CAPTURE["mask"]))
GOOD_MEAS = _part("measurements", _npy(CAPTURE["measurements"]))

CASES = {
    "missing role": (
        {"spec": SPEC},
        [GOOD_MEAS],
        "input role 'mask' is missing; system 'coded_exposure' needs 'measurements' and 'mask'.",
        "mask",
    ),
    "shapes disagree": (
        {"spec": SPEC},
        [GOOD_MEAS, _part("mask", _npy(CAPTURE["mask"][:, :6, :]))],
        "measurements frames are 8x8 but mask frames are 6x8; both must have the same (H, W).",
        "measurements",
    ),
    "nan": (
        {"spec": SPEC},
        [_part("measurements", _npy(_nan_measurements())), GOOD_MASK],
        "measurements contains nan at index [0, 2, 5]; every value must be finite. Replace "
        "NaN/Inf (saturated or dead pixels) before submitting.",
        "measurements",
    ),
    "inf": (
        {"spec": SPEC},
        [GOOD_MEAS, _part("mask", _npy(np.where(CAPTURE["mask"] > 0, np.inf, 0.0)))],
        None,
        "mask",
    ),
    "unknown system": (
        {"spec": json.dumps({"model": {"system": "holography"}})},
        [GOOD_MEAS, GOOD_MASK],
        f"unknown system 'holography'; known systems: {', '.join(sorted(SYSTEMS))}.",
        None,
    ),
    "unreadable part": (
        {"spec": SPEC},
        [GOOD_MEAS, _part("mask", b"GIF89a not an array")],
        "mask is not a readable array: send .npy, .npz, .mat (v5 or v7.3), or a TIFF, EXR or "
        "PNG image stack.",
        "mask",
    ),
    "unknown role": (
        {"spec": SPEC},
        [GOOD_MEAS, GOOD_MASK, _part("codes", _npy(CAPTURE["mask"]))],
        "unknown input role 'codes' for system 'coded_exposure'; its roles are: measurements, "
        "mask, ground_truth, bad_pixels.",
        "codes",
    ),
    "spec not json": (
        {"spec": "{model:"},
        [GOOD_MEAS, GOOD_MASK],
        "spec is not valid JSON (Expecting property name enclosed in double quotes at position 1).",
        None,
    ),
    "spec missing": (
        {},
        [GOOD_MEAS, GOOD_MASK],
        "the 'spec' part is missing; send the job spec JSON as a form field named 'spec'.",
        None,
    ),
    "firing order not a permutation": (
        {
            "spec": json.dumps(
                {
                    "model": {
                        "system": "flexible_voxels",
                        "block": 2,
                        "firing_order": [[0, 1], [1, 3]],
                    }
                }
            )
        },
        [GOOD_MEAS],
        "spec field 'model.flexible_voxels': firing_order must be a permutation of 0..3: every "
        "sub-interval exactly once per block.",
        None,
    ),
    "strobing code not M*L long": (
        {"spec": STROBING_SPEC},
        [_part("measurements", _npy(np.ones((5, 8, 8)))), _part("code", _npy(np.ones(19)))],
        "code must be (N,) with N = M*L = 5*4 = 20 slots (M frames of slots_per_frame 4); "
        "got shape [19].",
        "code",
    ),
    "strobing code not binary": (
        {"spec": STROBING_SPEC},
        [_part("measurements", _npy(np.ones((5, 8, 8)))), _part("code", _npy(np.full(20, 0.5)))],
        "code must be binary (0 or 1 per slot); entry 0 is 0.5.",
        "code",
    ),
    "strobing period range empty": (
        {
            "spec": json.dumps(
                {
                    "model": {
                        "system": "coded_strobing",
                        "slots_per_frame": 4,
                        "slot_seconds": 0.001,
                        "period_range_seconds": [0.01, 0.005],
                    }
                }
            )
        },
        [_part("measurements", _npy(np.ones((5, 8, 8)))), _part("code", _npy(np.ones(20)))],
        "spec field 'model.coded_strobing': period_range_seconds [0.01, 0.005] is empty: it "
        "needs 0 < min < max.",
        None,
    ),
    "cs_lds state_dim above the common measurements": (
        {
            "spec": json.dumps(
                {
                    "model": {
                        "system": "cs_lds",
                        "frame_shape": [8, 8],
                        "state_dim": 12,
                        "matrices_generator": {"seed": 0, "common": 10},
                    }
                }
            )
        },
        [_part("measurements", _npy(np.ones((6, 20))))],
        "state_dim 12 is larger than the 10 common measurements per frame, from which the "
        "states are estimated; use at most 10, or 'auto'.",
        None,
    ),
    "multi_exposure frames and lengths disagree": (
        {"spec": json.dumps({"model": {"system": "multi_exposure", "blur_lengths_px": [3, 5]}})},
        [_part("measurements", _npy(np.ones((3, 8, 8))))],
        "measurements hold 3 frames but blur_lengths_px has 2 entries; give one per frame.",
        "measurements",
    ),
    "single pixel Hadamard on a non-power-of-two frame": (
        {
            "spec": json.dumps(
                {
                    "model": {
                        "system": "single_pixel",
                        "image_shape": [6, 8],
                        "patterns_generator": {"type": "hadamard_scrambled", "seed": 0},
                    }
                }
            )
        },
        [_part("measurements", _npy(np.ones(10)))],
        "hadamard_scrambled patterns need N = H*W a power of two; 6x8 = 48 is not.",
        None,
    ),
    "single pixel dual-scale blocks that leave N_L not a power of two": (
        {
            "spec": json.dumps(
                {
                    "model": {
                        "system": "single_pixel",
                        "image_shape": [12, 16],
                        "frames": 2,
                        "patterns_generator": {"type": "dual_scale", "seed": 0, "block": 4},
                    }
                }
            )
        },
        [_part("measurements", _npy(np.ones(32)))],
        "dual_scale needs N_L = (H/b)(W/b) a power of two; (12/4)(16/4) = 12 is not.",
        None,
    ),
    "structured light patterns and images disagree on m": (
        {"spec": LIGHT_SPEC},
        [_part("measurements", _npy(LIGHT_MEAS)), _part("patterns", _npy(np.ones((5, 16))))],
        "patterns has 5 patterns (rows) but measurements has 4 images per time step; give one "
        "image per pattern.",
        "patterns",
    ),
    "structured light negative pattern": (
        {"spec": LIGHT_SPEC},
        [
            _part("measurements", _npy(LIGHT_MEAS)),
            _part("patterns", _npy(np.where(np.eye(4, 16) > 0, -0.5, 1.0))),
        ],
        "patterns has -0.5 at index [0, 0]; a projector's light cannot be negative (send 0/1 "
        "stripes or intensities >= 0).",
        "patterns",
    ),
    "structured light NaN pattern": (
        {"spec": LIGHT_SPEC},
        [
            _part("measurements", _npy(LIGHT_MEAS)),
            _part("patterns", _npy(np.where(np.eye(4, 16) > 0, np.nan, 1.0))),
        ],
        "patterns contains nan at index [0, 0]; every value must be finite. Replace NaN/Inf "
        "(saturated or dead pixels) before submitting.",
        "patterns",
    ),
    "structured light one depth slice": (
        {"spec": LIGHT_SPEC},
        [_part("measurements", _npy(LIGHT_MEAS)), _part("patterns", _npy(np.ones((4, 1))))],
        "patterns has D = 1 depth slice; a volume needs at least 2 (D is the number of columns "
        "of patterns).",
        "patterns",
    ),
    "a key the file does not hold": (
        {
            "spec": json.dumps(
                {"model": {"system": "coded_exposure"}, "inputs": {"measurements": {"key": "y"}}}
            )
        },
        [_part("measurements", LAB_MAT), GOOD_MASK],
        "measurements: the .mat file has no array 'y'; it holds mask, meas.",
        "measurements",
    ),
    "a .mat of several arrays and no key": (
        {"spec": SPEC},
        [_part("measurements", LAB_MAT), GOOD_MASK],
        "measurements: the .mat file holds 2 arrays (mask, meas); name the one to use as "
        "measurements with the spec's inputs.measurements.key (recon run / submit: --input "
        "measurements=PATH:KEY) or send a file with a single array.",
        "measurements",
    ),
    "axes that are not the role's letters": (
        {
            "spec": json.dumps(
                {
                    "model": {"system": "coded_exposure"},
                    "inputs": {"measurements": {"key": "meas", "axes": "HWT"}},
                }
            )
        },
        [_part("measurements", LAB_MAT), GOOD_MASK],
        "spec: inputs.measurements.axes 'HWT' is not an order of measurements's axes; its "
        "canonical letters are KHW or HW (K snapshot, H rows, W columns): give each once, in "
        "the order the file stores them.",
        None,
    ),
    "axes of another rank than the array": (
        {
            "spec": json.dumps(
                {"model": {"system": "coded_exposure"}, "inputs": {"measurements": {"axes": "KHW"}}}
            )
        },
        [_part("measurements", _npy(CAPTURE["measurements"][0])), GOOD_MASK],
        "inputs.measurements.axes 'KHW' names 3 axes, but the measurements array has 2 (shape "
        "[8, 8]).",
        "measurements",
    ),
    "a negative mask value": (
        {"spec": SPEC},
        [GOOD_MEAS, _part("mask", _npy(np.where(np.eye(8) > 0, -1.5, CAPTURE["mask"])))],
        "mask has -1.5 at index [0, 0, 0]; a mask is the light each pixel lets through in each "
        "sub-frame and cannot be negative (send 0/1 or calibrated transmissions >= 0).",
        "mask",
    ),
    "quality on a system without levels": (
        {"spec": json.dumps({**json.loads(STROBING_SPEC), "recon": {"quality": "best"}})},
        [GOOD_MEAS],
        "spec: recon.quality is for coded_exposure, flexible_voxels and multi_exposure; "
        "'coded_strobing' has one reconstruction, so leave recon.quality at auto.",
        None,
    ),
    "quality against the prior": (
        {
            "spec": json.dumps(
                {
                    "model": {"system": "coded_exposure"},
                    "recon": {"quality": "fast", "prior": "nonlocal_lowrank"},
                }
            )
        },
        [GOOD_MEAS, GOOD_MASK],
        "spec: recon.quality 'fast' is GAP with TV; it cannot run with "
        "recon.prior 'nonlocal_lowrank' and recon.solver 'auto' (leave them at auto, or drop "
        "recon.quality).",
        None,
    ),
    "wrong dtype": (
        {"spec": SPEC},
        [GOOD_MEAS, _part("mask", _npy(CAPTURE["mask"].astype(np.complex64)))],
        "mask: the .npy file declares dtype complex64, which is not a real number type; send "
        "integers or floats (8/16-bit, float16/32/64).",
        "mask",
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_is_422_before_queueing(service: RunningService, case: str) -> None:
    data, files, detail, role = CASES[case]
    queue = job_queue(Redis.from_url(service.redis_url))
    jobs_before = set(queue.get_job_ids()) | set(queue.finished_job_registry.get_job_ids())
    with service.client() as client:
        response = client.post("/v1/jobs", data=data, files=files)
    assert response.status_code == 422, response.text
    assert response.headers["content-type"] == "application/problem+json"
    body = response.json()
    assert body["type"] == "about:blank"
    assert body["title"] == "Invalid input"
    assert body["status"] == 422
    assert body["instance"] == "/v1/jobs"
    # a role's shape at fault also says how to name a stored axis order (tests/io/test_input_layout)
    sentence, hint, _ = body["detail"].partition(" If a file stores its array in another axis")
    assert not hint or role is not None
    if detail is not None:
        assert sentence == detail
    else:
        assert "every value must be finite" in body["detail"]
    assert body.get("role") == role
    jobs_after = set(queue.get_job_ids()) | set(queue.finished_job_registry.get_job_ids())
    assert jobs_after == jobs_before


def test_oversized_upload_is_413(service: RunningService) -> None:
    huge = _part("measurements", b"\0" * (9 << 20))  # the suite's limit is 8 MiB
    with service.client() as client:
        response = client.post("/v1/jobs", data={"spec": SPEC}, files=[huge, GOOD_MASK])
    assert response.status_code == 413
    assert response.json()["detail"].startswith("the upload is over the limit of 8388608 bytes")


def test_json_body_instead_of_multipart_is_422(service: RunningService) -> None:
    with service.client() as client:
        response = client.post("/v1/jobs", json={"model": {"system": "coded_exposure"}})
    assert response.status_code == 422
    assert response.json()["detail"].startswith("send the capture as multipart/form-data")
