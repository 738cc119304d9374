"""`recon run` writes exactly a job's outputs; `recon serve` explains a missing redis-server."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from scenes import simulate_coded_exposure
from tests.conftest import REPO


def _recon(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "recon_cli.main", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )


def test_run_writes_the_job_outputs(tmp_path: Path) -> None:
    capture = simulate_coded_exposure(snapshots=1, frames_per_snapshot=8, height=32, width=32)
    args = []
    for role, array in capture.items():
        np.save(tmp_path / f"{role}.npy", array)
        args += ["--input", f"{role}={tmp_path / f'{role}.npy'}"]
    (tmp_path / "spec.json").write_text(
        json.dumps({"model": {"system": "coded_exposure"}, "recon": {"data_scale": 255}})
    )
    out = tmp_path / "out"
    done = _recon("run", str(tmp_path / "spec.json"), *args, "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in out.iterdir()) == [
        "preview.gif",
        "preview.png",
        "report.json",
        "result.npy",
        "result.tif",
    ]
    report = json.loads((out / "report.json").read_text())
    assert report["result_shape"] == [8, 32, 32]
    import hashlib

    assert report["provenance"]["inputs_sha256"] == {
        role: hashlib.sha256((tmp_path / f"{role}.npy").read_bytes()).hexdigest()
        for role in capture
    }
    assert report["metrics"]["psnr"] == json.loads(done.stdout)["metrics"]["psnr"]
    assert np.load(out / "result.npy").shape == (8, 32, 32)


def test_run_refuses_bad_input_with_a_sentence(tmp_path: Path) -> None:
    np.save(tmp_path / "m.npy", np.ones((4, 8, 8)))
    (tmp_path / "spec.json").write_text(json.dumps({"model": {"system": "coded_exposure"}}))
    done = _recon(
        "run",
        str(tmp_path / "spec.json"),
        "--input",
        f"mask={tmp_path / 'm.npy'}",
        "--out",
        str(tmp_path / "out"),
    )
    assert done.returncode == 2
    assert done.stderr.strip() == (
        "recon run: input role 'measurements' is missing; system 'coded_exposure' needs "
        "'measurements' and 'mask'."
    )
    assert not (tmp_path / "out").exists()


def test_serve_without_redis_says_how_to_install_it(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "REDIS_URL"}
    env["PATH"] = str(Path(sys.executable).parent)  # python, but no redis-server
    done = _recon("serve", "--port", "1", "--data-dir", str(tmp_path), env=env)
    assert done.returncode == 2
    assert (
        "redis-server was not found on PATH; install it (Debian/Ubuntu: 'apt-get install "
        "redis-server'" in done.stderr
    )


def _capture_files(tmp_path: Path, **casts) -> list[str]:
    capture = simulate_coded_exposure(snapshots=1, frames_per_snapshot=8, height=32, width=32)
    args = []
    for role, array in capture.items():
        np.save(tmp_path / f"{role}.npy", array.astype(casts.get(role, array.dtype)))
        args += ["--input", f"{role}={tmp_path / f'{role}.npy'}"]
    (tmp_path / "spec.json").write_text(
        json.dumps({"model": {"system": "coded_exposure"}, "recon": {"data_scale": 255}})
    )
    return args


def test_run_with_half_and_8_bit_inputs(tmp_path: Path) -> None:
    args = _capture_files(tmp_path, measurements=np.float16, mask=np.uint8)
    done = _recon("run", str(tmp_path / "spec.json"), *args, "--out", str(tmp_path / "out"))
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["metrics"]["psnr"] > 22.0
    assert np.load(tmp_path / "out" / "result.npy").dtype == np.float32


def test_run_refuses_nan_naming_role_and_index(tmp_path: Path) -> None:
    args = _capture_files(tmp_path)
    meas = np.load(tmp_path / "measurements.npy")
    meas[0, 4, 9] = np.nan
    np.save(tmp_path / "measurements.npy", meas)
    done = _recon("run", str(tmp_path / "spec.json"), *args, "--out", str(tmp_path / "out"))
    assert done.returncode == 2
    assert done.stderr.startswith("recon run: measurements contains nan at index [0, 4, 9]")


def test_recon_run_refuses_an_hdf5_input_that_points_outside_itself(tmp_path: Path) -> None:
    from tests.io import hostile_files as hostile

    secret = tmp_path / "secret.txt"
    secret.write_bytes(b"password=hunter2\n" * 8)
    meas = hostile.external_storage(tmp_path / "meas.mat", secret, 136)
    np.save(tmp_path / "mask.npy", np.ones((1, 136, 1)))
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps({"model": {"system": "coded_exposure"}}))
    done = _recon(
        "run", str(spec), "--input", f"measurements={meas}", "--input",
        f"mask={tmp_path / 'mask.npy'}", "--out", str(tmp_path / "out"),
    )  # fmt: skip
    assert done.returncode == 2
    assert "external storage is refused" in done.stderr
    assert not (tmp_path / "out" / "result.npy").exists()


def _run_json(spec: dict, args: list[str], out: Path) -> dict:
    spec_path = out.parent / f"{out.name}.spec.json"
    spec_path.write_text(json.dumps(spec))
    done = _recon("run", str(spec_path), *args, "--out", str(out))
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_run_reads_a_mat_file_as_stored_by_key_and_axes(tmp_path: Path) -> None:
    """One .mat, MATLAB's (H, W, T), three arrays: --input ROLE=PATH:KEY and --axes give the
    same result as the arrays converted by hand."""
    from scipy.io import savemat

    capture = simulate_coded_exposure(snapshots=2, frames_per_snapshot=8, height=32, width=32)
    savemat(tmp_path / "lab.mat", {k[:4]: np.moveaxis(a, 0, -1) for k, a in capture.items()})
    canonical = []
    for role, array in capture.items():
        np.save(tmp_path / f"{role}.npy", array)
        canonical += ["--input", f"{role}={tmp_path / f'{role}.npy'}"]
    spec = {"model": {"system": "coded_exposure"}, "recon": {"prior": "tv", "data_scale": 255}}
    expected = _run_json(spec, canonical, tmp_path / "canonical")
    mat = tmp_path / "lab.mat"
    as_stored = [
        *("--input", f"measurements={mat}:meas", "--axes", "measurements=HWK"),
        *("--input", f"mask={mat}:mask", "--axes", "mask=HWT"),
        *("--input", f"ground_truth={mat}:grou", "--axes", "ground_truth=HWT"),
    ]
    got = _run_json(spec, as_stored, tmp_path / "stored")
    assert got["metrics"]["psnr"] == expected["metrics"]["psnr"] > 20
    np.testing.assert_array_equal(
        np.load(tmp_path / "stored" / "result.npy"), np.load(tmp_path / "canonical" / "result.npy")
    )
    # the same said in the spec instead of on the command line
    in_spec = {
        **spec,
        "inputs": {"measurements": {"key": "meas", "axes": "HWK"}, "mask": {"axes": "HWT"}},
    }
    got = _run_json(
        in_spec, ["--input", f"measurements={mat}", "--input", f"mask={mat}"], tmp_path / "spec"
    )
    assert got["residual"] == expected["residual"]

    done = _recon(
        "run", str(tmp_path / "stored.spec.json"), "--input", f"measurements={mat}:nope",
        "--input", f"mask={mat}", "--out", str(tmp_path / "bad"),
    )  # fmt: skip
    assert done.returncode == 2
    assert (
        "measurements: the .mat file has no array 'nope'; it holds grou, mask, meas." in done.stderr
    )
    assert not (tmp_path / "bad").exists()


def test_the_sci_files_as_shipped_run_with_only_input_and_axes(tmp_path: Path) -> None:
    from bench.sci_data import load_scene, sci_data_dir

    shipped = sci_data_dir() / "drop40_cacti.mat"
    if not shipped.is_file():
        import pytest

        pytest.skip(f"SCI reference data not found at {sci_data_dir()}")
    spec = {"model": {"system": "coded_exposure"}, "recon": {"prior": "tv", "data_scale": 255}}
    got = _run_json(
        spec,
        [
            *("--input", f"measurements={shipped}:meas", "--axes", "measurements=HWK"),
            *("--input", f"mask={shipped}:mask", "--axes", "mask=HWT"),
            *("--input", f"ground_truth={shipped}:orig", "--axes", "ground_truth=HWT"),
        ],
        tmp_path / "shipped",
    )
    scene = load_scene("drop40")  # the bench's own conversion (scipy loadmat, moveaxis)
    args = []
    for role, key in [("measurements", "meas"), ("mask", "mask"), ("ground_truth", "orig")]:
        np.save(tmp_path / f"{role}.npy", scene[key])
        args += ["--input", f"{role}={tmp_path / f'{role}.npy'}"]
    converted = _run_json(spec, args, tmp_path / "converted")
    assert got["metrics"]["psnr"] == converted["metrics"]["psnr"] > 33
