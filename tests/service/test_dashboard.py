"""The dashboard at / in a real headless Chromium, against the real API and worker: the list
shows a finished job, its page shows the preview and the report, a running job shows its live
iterate and can be finished now or canceled, reprocess and submit work from the page, a bad
spec is refused before it is sent, and with API keys the page asks for one and shows only that
key's jobs. Assertions are on the DOM, never on pixels."""

from __future__ import annotations

import json
import os
import re
import subprocess
import uuid
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from selenium.webdriver.common.by import By

from jobqueue.embedded import free_port
from recon_cli.serve import api_command
from scenes import simulate_coded_exposure
from service.auth import add_key
from tests.conftest import REPO, RunningService, stop_process, wait_until_healthy
from tests.service.browser import (
    console_errors,
    image_loaded,
    screenshot,
    start_browser,
    wait_for,
)
from tests.service.uploads import capture_files, wait_for_job

FAST = {"model": {"system": "coded_exposure"}, "recon": {"data_scale": 255.0, "prior": "tv"}}
# GAP-TV for up to 100 000 iterations: runs for minutes unless finished or canceled
LONG = {**FAST, "recon": {**FAST["recon"], "max_iter": 100_000}}


@pytest.fixture(scope="module")
def capture() -> dict[str, np.ndarray]:
    return simulate_coded_exposure(snapshots=2, frames_per_snapshot=8, height=32, width=32, seed=5)


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory):
    driver = start_browser(tmp_path_factory.mktemp("chromium-profile"))
    try:
        yield driver
    finally:
        driver.quit()


def _submit(client: httpx.Client, spec: dict, capture, tags: list[str], headers=None) -> str:
    response = client.post(
        "/v1/jobs",
        data={"spec": json.dumps(spec), "tags": ",".join(tags)},
        files=capture_files(capture),
        headers=headers or {},
    )
    assert response.status_code == 202, response.text
    return response.json()["id"]


@pytest.fixture(scope="module")
def finished(service: RunningService, capture) -> dict:
    tag = f"dash-{uuid.uuid4().hex[:8]}"
    with service.client() as client:
        job_id = _submit(client, FAST, capture, [tag])
        status = wait_for_job(client, job_id)
        assert status["state"] == "COMPLETE", status
        report = client.get(f"/v1/jobs/{job_id}/outputs/report.json").json()
    return {"id": job_id, "tag": tag, "status": status, "report": report}


def _state(browser) -> str:
    return browser.find_element(By.ID, "job-state").text


def _open_job(browser, service: RunningService, job_id: str) -> None:
    browser.get(f"{service.url}/#/jobs/{job_id}")
    wait_for(lambda: _state(browser), f"job {job_id}'s page")


def test_the_list_shows_a_finished_job(browser, service, finished, tmp_path: Path) -> None:
    browser.get(f"{service.url}/#/?tag={finished['tag']}")
    row = wait_for(
        lambda: browser.find_element(By.CSS_SELECTOR, f"tr[data-job='{finished['id']}']"),
        "the finished job's row",
    )
    wait_for(lambda: "COMPLETE" in row.text, "the row's state")
    assert "coded_exposure" in row.text and finished["tag"] in row.text and "100%" in row.text
    # the tag filter is applied: every row carries it
    rows = browser.find_elements(By.CSS_SELECTOR, "tr.job-row")
    assert rows and all(finished["tag"] in r.text for r in rows)
    screenshot(browser, tmp_path, "dashboard-list")
    row.find_element(By.TAG_NAME, "a").click()
    wait_for(lambda: browser.current_url.endswith(f"#/jobs/{finished['id']}"), "the job page")
    assert console_errors(browser) == []


def test_the_job_page_shows_the_preview_and_the_report(
    browser, service, finished, tmp_path: Path
) -> None:
    _open_job(browser, service, finished["id"])
    wait_for(lambda: image_loaded(browser, "#preview"), "the animated preview")
    preview = browser.find_element(By.ID, "preview")
    assert "preview.gif" in preview.get_attribute("alt")
    report = finished["report"]
    model = browser.find_element(By.ID, "model").text
    # every model choice with its reason beside it
    assert report["model"]["prior"] in model and report["model"]["prior_reason"] in model
    assert report["model"]["solver_reason"] in model
    summary = browser.find_element(By.ID, "report-summary").text
    assert f"{report['solver']['iterations']} iterations" in summary
    assert report["solver"]["stop_reason"] in summary
    metrics = browser.find_element(By.ID, "metrics").text
    shown_psnr = float(re.search(r"PSNR\s+([0-9.]+) dB", metrics).group(1))
    assert shown_psnr == pytest.approx(report["metrics"]["psnr"], abs=0.01)
    assert browser.find_elements(By.CSS_SELECTOR, "#residual-plot canvas")
    assert set(browser.find_element(By.ID, "timings").text.split()) >= {"solve", "total"}
    names = [a.text for a in browser.find_elements(By.CSS_SELECTOR, "#downloads a")]
    assert names == finished["status"]["outputs"] and "preview.gif" in names
    screenshot(browser, tmp_path, "dashboard-job")
    assert console_errors(browser) == []


def test_a_running_job_shows_its_iterate_and_finishes_now(
    browser, service, capture, tmp_path: Path
) -> None:
    with service.client() as client:
        job_id = _submit(client, LONG, capture, ["dash-live"])
        try:
            _open_job(browser, service, job_id)
            wait_for(lambda: image_loaded(browser, "#live-preview"), "the live preview", 90)
            assert browser.find_elements(By.CSS_SELECTOR, "#live-residual canvas")
            assert "iteration" in browser.find_element(By.ID, "live-note").text
            screenshot(browser, tmp_path, "dashboard-running")
            browser.find_element(By.ID, "finish").click()
            wait_for(lambda: _state(browser) == "COMPLETE", "the finished state", 60)
            wait_for(lambda: browser.find_elements(By.ID, "finished-early"), "the early-stop note")
            report = client.get(f"/v1/jobs/{job_id}/outputs/report.json").json()
        finally:
            client.post(f"/v1/jobs/{job_id}/cancel")  # never leave the worker busy
    assert report["finished_early"] is True
    assert 0 < report["solver"]["iterations"] < 100_000
    assert "finished early on request" in report["solver"]["stop_reason"]
    assert report["metrics"]["psnr"] > 15.0  # the iterate reached, written as a result


def test_a_running_job_is_canceled_from_its_page(browser, service, capture) -> None:
    with service.client() as client:
        job_id = _submit(client, LONG, capture, ["dash-cancel"])
        try:
            _open_job(browser, service, job_id)
            wait_for(lambda: _state(browser) == "RUNNING", "the running state", 90)
            browser.find_element(By.ID, "cancel").click()
            wait_for(lambda: _state(browser) == "CANCELED", "the canceled state", 60)
            assert not browser.find_elements(By.ID, "cancel")  # nothing left to cancel
        finally:
            client.post(f"/v1/jobs/{job_id}/cancel")
        assert client.get(f"/v1/jobs/{job_id}").json()["state"] == "CANCELED"


def _set_text(browser, element_id: str, text: str) -> None:
    browser.execute_script(
        "const a = document.getElementById(arguments[0]); a.value = arguments[1];",
        element_id,
        text,
    )


def test_reprocess_with_an_edited_spec(browser, service, finished) -> None:
    _open_job(browser, service, finished["id"])
    browser.find_element(By.ID, "reprocess-open").click()
    area = wait_for(lambda: browser.find_element(By.ID, "reprocess-spec"), "the spec editor")
    spec = json.loads(area.get_attribute("value"))
    assert spec["recon"]["prior"] == "tv" and spec["recon"]["precision"] == "float32"
    spec["recon"]["max_iter"] = 7
    _set_text(browser, "reprocess-spec", json.dumps(spec))
    browser.find_element(By.ID, "reprocess-send").click()
    wait_for(
        lambda: (
            "#/jobs/" in browser.current_url and not browser.current_url.endswith(finished["id"])
        ),
        "the new job's page",
    )
    new_id = browser.current_url.rsplit("/", 1)[1]
    wait_for(lambda: _state(browser) == "COMPLETE", "the reprocessed job to complete", 90)
    assert finished["id"] in browser.find_element(By.ID, "job-header").text  # its parent
    with service.client() as client:
        status = client.get(f"/v1/jobs/{new_id}").json()
        report = client.get(f"/v1/jobs/{new_id}/outputs/report.json").json()
    assert status["parent"] == finished["id"]
    assert report["solver"]["iterations"] == 7


def _open_submit(browser, service) -> None:
    browser.get(f"{service.url}/#/submit")
    wait_for(lambda: browser.find_elements(By.CSS_SELECTOR, "input[data-role='mask']"), "the roles")


def test_a_capture_is_submitted_from_the_page(browser, service, capture, tmp_path: Path) -> None:
    _open_submit(browser, service)
    shown = json.loads(browser.find_element(By.ID, "submit-spec").get_attribute("value"))
    assert shown["model"]["system"] == "coded_exposure"
    assert shown["recon"]["quality"] == "auto"  # the schema's defaults
    for role in ("measurements", "mask"):
        np.save(tmp_path / f"{role}.npy", capture[role])
        field = browser.find_element(By.CSS_SELECTOR, f"input[data-role='{role}']")
        field.send_keys(str(tmp_path / f"{role}.npy"))
    shown["recon"].update(prior="tv", data_scale=255.0)
    _set_text(browser, "submit-spec", json.dumps(shown))
    browser.find_element(By.ID, "submit-tags").send_keys("from-the-page")
    browser.find_element(By.ID, "submit-send").click()
    wait_for(lambda: "#/jobs/" in browser.current_url, "the new job's page")
    job_id = browser.current_url.rsplit("/", 1)[1]
    wait_for(lambda: _state(browser) == "COMPLETE", "the submitted job to complete", 90)
    with service.client() as client:
        status = client.get(f"/v1/jobs/{job_id}").json()
    assert status["tags"] == ["from-the-page"]


def test_a_bad_spec_is_refused_before_it_is_sent(browser, service) -> None:
    with service.client() as client:
        before = len(client.get("/v1/jobs", params={"limit": 200}).json()["jobs"])
    _open_submit(browser, service)
    spec = json.loads(browser.find_element(By.ID, "submit-spec").get_attribute("value"))
    spec["recon"]["max_iter"] = 0
    spec["recon"]["colour"] = "yes"
    _set_text(browser, "submit-spec", json.dumps(spec))
    browser.find_element(By.ID, "submit-send").click()
    errors = wait_for(
        lambda: browser.find_element(By.ID, "submit-errors").text, "the validation errors"
    )
    assert "recon.max_iter" in errors and "recon.colour: is not an option here" in errors
    with service.client() as client:
        assert len(client.get("/v1/jobs", params={"limit": 200}).json()["jobs"]) == before


@pytest.fixture()
def keyed_service(service: RunningService, tmp_path: Path) -> Iterator[tuple[str, str, str]]:
    """A second API process with API keys (alice and bob), on its own Redis database and
    store; no worker, so its jobs stay queued."""
    keys_file = tmp_path / "keys"
    alice, bob = add_key(keys_file, "alice"), add_key(keys_file, "bob")
    port = free_port()
    env = {
        **os.environ,
        "REDIS_URL": service.redis_url.rsplit("/", 1)[0] + "/9",
        "RECON_DATA_DIR": str(tmp_path / "store"),
        "RECON_API_KEYS_FILE": str(keys_file),
    }
    log = tmp_path / "api.log"
    api = subprocess.Popen(
        api_command(port), env=env, cwd=REPO, stdout=log.open("w"), stderr=subprocess.STDOUT
    )
    url = f"http://127.0.0.1:{port}"
    try:
        wait_until_healthy(url, api, log)
        yield url, alice, bob
    finally:
        stop_process(api)


def test_with_api_keys_the_page_asks_for_one_and_shows_its_jobs(
    browser, keyed_service, capture
) -> None:
    url, alice, bob = keyed_service
    with httpx.Client(base_url=url, timeout=60) as client:
        mine = _submit(client, FAST, capture, ["alice"], {"Authorization": f"Bearer {alice}"})
        theirs = _submit(client, FAST, capture, ["bob"], {"Authorization": f"Bearer {bob}"})
    browser.get(url + "/")
    browser.execute_script("localStorage.clear();")
    browser.get(url + "/#/")
    prompt = browser.find_element(By.ID, "key-prompt")
    wait_for(prompt.is_displayed, "the key prompt")
    browser.find_element(By.ID, "key-input").send_keys("not-a-key")
    browser.find_element(By.CSS_SELECTOR, "#key-form button").click()
    wait_for(
        lambda: "not valid" in browser.find_element(By.ID, "key-error").text,
        "the wrong key's sentence",
    )
    browser.find_element(By.ID, "key-input").send_keys(alice)
    browser.find_element(By.CSS_SELECTOR, "#key-form button").click()
    wait_for(
        lambda: browser.find_elements(By.CSS_SELECTOR, f"tr[data-job='{mine}']"), "alice's job"
    )
    assert not prompt.is_displayed()
    assert not browser.find_elements(By.CSS_SELECTOR, f"tr[data-job='{theirs}']")
    assert len(browser.find_elements(By.CSS_SELECTOR, "tr.job-row")) == 1
    browser.execute_script("localStorage.clear();")


def test_a_volume_is_shown_as_orthogonal_slices_with_sliders(browser, service) -> None:
    from scenes import simulate_structured_light

    volume = simulate_structured_light(depth=12, height=6, width=8, patterns=6)
    spec = {"model": {"system": "structured_light", "method": "auto"}}
    with service.client() as client:
        job_id = _submit(client, spec, volume, ["dash-volume"])
        assert wait_for_job(client, job_id)["state"] == "COMPLETE"
    _open_job(browser, service, job_id)
    canvases = wait_for(
        lambda: browser.find_elements(By.CSS_SELECTOR, "canvas.slice"), "the volume's slices"
    )
    sizes = [(int(c.get_attribute("height")), int(c.get_attribute("width"))) for c in canvases]
    assert sizes == [(6, 8), (12, 8), (12, 6)]  # (H, W) at a depth, (D, W) at a row, (D, H)
    captions = browser.find_elements(By.CSS_SELECTOR, ".slices figcaption")
    assert captions[0].text == "depth 6 of 12"
    slider = browser.find_elements(By.CSS_SELECTOR, ".slices input[type=range]")[0]
    browser.execute_script(
        "arguments[0].value = 2; arguments[0].dispatchEvent(new Event('input'));", slider
    )
    assert captions[0].text == "depth 2 of 12"


def test_a_photodiode_series_is_plotted(browser, service) -> None:
    from scenes import simulate_coded_strobing

    capture = simulate_coded_strobing(frames=50, height=1, width=1, harmonics=3, seed=3)
    series = {
        "measurements": capture["measurements"][:, 0, 0],
        "code": capture["code"],
        "ground_truth": capture["ground_truth"][:, 0, 0],
    }
    spec = {
        "model": {
            "system": "coded_strobing",
            "slots_per_frame": 80,
            "slot_seconds": 1 / 2000,
            "period_seconds": 1 / 97.3,
        },
        "recon": {"data_scale": 255.0},
    }
    with service.client() as client:
        job_id = _submit(client, spec, series, ["dash-series"])
        assert wait_for_job(client, job_id)["state"] == "COMPLETE"
    _open_job(browser, service, job_id)
    plot = wait_for(
        lambda: browser.find_element(By.CSS_SELECTOR, "#series-plot canvas"), "the series plot"
    )
    assert plot.get_attribute("aria-label") == "the recovered series"
    assert not browser.find_elements(By.ID, "preview")  # a plot, not a picture
