"""A role's array named by key and stored in any axis order reads back canonical; bad layouts
get one sentence naming the role and what exists."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from scipy.io import savemat

from api_schemas import InputProblem, parse_spec
from api_schemas.layout import LETTERS, to_canonical
from api_schemas.spec import SYSTEMS
from recon_io import read_inputs

MASK = (np.random.default_rng(0).random((4, 6, 10)) < 0.5).astype(np.float32)  # (T, H, W)
MEAS = np.random.default_rng(1).random((2, 6, 10)).astype(np.float32)  # (K, H, W)


@pytest.mark.parametrize("stored", ["".join(p) for p in itertools.permutations("THW")])
def test_every_stored_order_reads_back_canonical(stored: str) -> None:
    as_stored = np.transpose(MASK, ["THW".index(c) for c in stored])
    back = to_canonical(as_stored, "mask", stored, ("THW",))
    np.testing.assert_array_equal(back, MASK)
    assert back.flags.c_contiguous


def test_a_mat_file_as_labs_store_it(tmp_path: Path) -> None:
    """One MATLAB file, (H, W, T) as MATLAB stores it, several arrays: key and axes per role."""
    path = tmp_path / "capture.mat"
    savemat(path, {"meas": np.moveaxis(MEAS, 0, -1), "mask": np.moveaxis(MASK, 0, -1)})
    spec = parse_spec(
        {
            "model": {"system": "coded_exposure"},
            "inputs": {"measurements": {"key": "meas", "axes": "HWK"}, "mask": {"axes": "HWT"}},
        }
    )
    arrays = read_inputs(spec, {"measurements": path, "mask": path})
    np.testing.assert_array_equal(arrays["measurements"], MEAS)
    np.testing.assert_array_equal(arrays["mask"], MASK)  # no key: the array named after the role


def test_without_a_key_the_file_with_several_arrays_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "capture.mat"
    savemat(path, {"meas": MEAS, "orig": MEAS})
    spec = parse_spec({"model": {"system": "coded_exposure"}})
    with pytest.raises(InputProblem, match=r"holds 2 arrays \(meas, orig\).*inputs\.measurements"):
        read_inputs(spec, {"measurements": path})
    wrong = parse_spec(
        {"model": {"system": "coded_exposure"}, "inputs": {"measurements": {"key": "y"}}}
    )
    with pytest.raises(InputProblem, match=r"has no array 'y'; it holds meas, orig"):
        read_inputs(wrong, {"measurements": path})


def test_axes_that_name_another_rank_are_refused(tmp_path: Path) -> None:
    np.save(tmp_path / "m.npy", MEAS[0])
    spec = parse_spec(
        {"model": {"system": "coded_exposure"}, "inputs": {"measurements": {"axes": "HWK"}}}
    )
    with pytest.raises(InputProblem, match=r"names 3 axes, but the measurements array has 2"):
        read_inputs(spec, {"measurements": tmp_path / "m.npy"})


@pytest.mark.parametrize(
    ("inputs", "detail"),
    [
        (
            {"mask": {"axes": "HWK"}},
            "spec: inputs.mask.axes 'HWK' is not an order of mask's axes; its canonical "
            "letters are THW (T sub-frame time, H rows, W columns): give each once, in the "
            "order the file stores them.",
        ),
        (
            {"mask": {"axes": "TTW"}},
            "spec: inputs.mask.axes 'TTW' is not an order of mask's axes; its canonical "
            "letters are THW (T sub-frame time, H rows, W columns): give each once, in the "
            "order the file stores them.",
        ),
        (
            {"code": {"key": "c"}},
            "spec: inputs names role 'code', which system 'coded_exposure' does not have; its "
            "roles are: measurements, mask, ground_truth, bad_pixels.",
        ),
        ({"mask": {"axes": "hwt"}}, "spec field 'inputs.mask.axes': String should match"),
        ({"mask": {"colour": 1}}, "spec field 'inputs.mask.colour': Extra inputs are not"),
    ],
)
def test_bad_layouts_are_one_sentence(inputs: dict, detail: str) -> None:
    with pytest.raises(InputProblem) as caught:
        parse_spec({"model": {"system": "coded_exposure"}, "inputs": inputs})
    assert caught.value.detail.startswith(detail)


def test_a_shape_that_does_not_fit_says_how_to_name_the_order() -> None:
    from api_schemas.inputs import check_inputs

    spec = parse_spec({"model": {"system": "coded_exposure"}})
    with pytest.raises(
        InputProblem, match=r"--axes ROLE=LETTERS\); canonical: measurements KHW or HW, mask THW\.$"
    ):
        check_inputs(spec, {"measurements": MEAS, "mask": np.moveaxis(MASK, 0, -1)})


@pytest.mark.parametrize("system", sorted(SYSTEMS))
def test_every_role_of_every_system_has_canonical_letters(system: str) -> None:
    model = SYSTEMS[system]
    roles = model.required_roles + model.optional_roles
    assert set(model.role_axes) == set(roles)
    for orders in model.role_axes.values():
        assert len({len(o) for o in orders}) == len(orders)  # one order per rank
        assert all(set(o) <= set(LETTERS) and len(set(o)) == len(o) for o in orders)


def test_the_readme_table_gives_every_role_its_letters() -> None:
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    rows = [
        line for line in readme.splitlines() if line.startswith("| `") and " canonical" not in line
    ]
    for system, model in SYSTEMS.items():
        row = next(r for r in rows if f"`{system}`" in r.split("|")[1] and r.count("|") == 3)
        for role, orders in model.role_axes.items():
            assert f"`{role}` {' or '.join(orders)}" in row, (system, role)
