"""Hostile files: nothing out of the file is ever read, no declared size is allocated before it
is checked, and any bytes at all give an array or one InputProblem, with bounded memory."""

from __future__ import annotations

import io
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.io import savemat

from api_schemas import InputProblem
from recon_io import read_array
from tests.io import hostile_files as hostile

SECRET = b"root:x:0:0:root:/root:/bin/bash\n" * 4


def _refused(path: Path, match: str, max_elements: int = 1 << 28) -> str:
    with pytest.raises(InputProblem, match=match) as info:
        read_array(path, "measurements", max_elements=max_elements)
    assert str(path.parent) not in info.value.detail
    return info.value.detail


def test_external_raw_storage_is_refused_and_the_target_never_read(tmp_path: Path) -> None:
    target = tmp_path / "passwd"
    target.write_bytes(SECRET)
    path = hostile.external_storage(tmp_path / "x.mat", target, len(SECRET))
    detail = _refused(path, "external storage is refused")
    assert "root" not in detail


def test_external_links_and_virtual_datasets_are_refused(tmp_path: Path) -> None:
    _refused(hostile.external_link(tmp_path / "l.mat", tmp_path / "o1.h5"), "external links")
    _refused(hostile.virtual_dataset(tmp_path / "v.mat", tmp_path / "o2.h5"), "virtual dataset")


def test_soft_links_only_inside_the_file(tmp_path: Path) -> None:
    _refused(hostile.soft_link(tmp_path / "d.mat", "/nowhere"), "points to nothing in the file")
    _refused(hostile.soft_link(tmp_path / "l.mat", "/a", loop=True), "loops or chains")
    inside = read_array(hostile.soft_link(tmp_path / "ok.mat", "/data"), "measurements")
    np.testing.assert_array_equal(inside, np.arange(12, dtype=np.float32).reshape(3, 4).T)


def test_groups_and_non_numeric_datasets_are_refused(tmp_path: Path) -> None:
    def build(f):
        f.create_group("measurements")

    _refused(hostile.mat73(tmp_path / "g.mat", build), "is a group, not an array")

    def strings(f):
        f["measurements"] = np.array([b"abc", b"def"])

    _refused(hostile.mat73(tmp_path / "s.mat", strings), "not a real number type")


@pytest.mark.parametrize(
    ("maker", "what"),
    [
        (hostile.lying_npy, ".npy file"),
        (hostile.lying_npz, ".npz member 'measurements'"),
        (hostile.unwritten_chunked, "HDF5 dataset '/measurements'"),
    ],
)
def test_declared_sizes_are_checked_before_allocating(tmp_path: Path, maker, what: str) -> None:
    path = maker(tmp_path / "huge")
    tracemalloc.start()
    try:
        _refused(path, f"the {what} declares shape \\[1000000, 1000000\\], 1000000000000 values")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 4 << 20


@pytest.fixture(scope="module")
def bombs(tmp_path_factory) -> dict[str, Path]:
    """2^26 zero bytes inside each, four times the 2^24-value limit these tests read under
    (the service's own limit meets the 2^29-byte bombs in tests/service/test_hardening.py)."""
    root = tmp_path_factory.mktemp("bombs")
    n = 1 << 26
    return {
        "npz": hostile.npz_bomb(root / "bomb.npz", n),
        "hdf5": hostile.hdf5_bomb(root / "bomb.mat", n),
        "mat5": hostile.mat5_bomb(root / "bomb5.mat", n),
    }


@pytest.mark.parametrize("kind", ["npz", "hdf5", "mat5"])
def test_compression_bombs_are_refused_from_their_headers(bombs, kind: str) -> None:
    assert bombs[kind].stat().st_size < 1 << 20
    tracemalloc.start()
    try:
        _refused(bombs[kind], "67108864 values, over the limit of 16777216", 1 << 24)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 8 << 20


def test_mat5_data_longer_than_its_dimensions_is_never_inflated(tmp_path: Path) -> None:
    path = hostile.mat5_bomb(tmp_path / "lie.mat", n=4, stored_n=1 << 26)
    tracemalloc.start()
    try:
        _refused(path, "ends before its data does")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 8 << 20


def test_npz_reads_only_the_named_member(tmp_path: Path, bombs) -> None:
    """The role's array is read; a bomb beside it in the archive is never decoded."""
    path = tmp_path / "two.npz"
    with zipfile.ZipFile(bombs["npz"]) as src, zipfile.ZipFile(path, "w") as dst:
        dst.writestr(src.getinfo("measurements.npy"), src.read("measurements.npy"))
        buf = io.BytesIO()
        np.save(buf, np.ones((2, 3), np.float32))
        dst.writestr("mask.npy", buf.getvalue())
    tracemalloc.start()
    try:
        np.testing.assert_array_equal(read_array(path, "mask"), np.ones((2, 3), np.float32))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 8 << 20


def test_garbage_behind_a_valid_signature_is_one_sentence(tmp_path: Path) -> None:
    npz = tmp_path / "nomagic.npz"
    with zipfile.ZipFile(npz, "w") as z:
        z.writestr("measurements.npy", b"this is not an array")
    _refused(npz, "is not a .npy array")
    mat = tmp_path / "garbage.mat"
    mat.write_bytes(hostile.mat5_header() + bytes(range(256)) * 4)
    _refused(mat, "the .mat file ends inside a variable")


# --- property tests: mutated files of every format -------------------------------------------


def _file_bytes(fmt: str, tmp: Path) -> bytes:
    data = np.random.default_rng(0).random((2, 6, 5)).astype(np.float32)
    path = tmp / f"seed.{fmt}"
    if fmt == "npy":
        np.save(path, data)
    elif fmt == "npz":
        np.savez_compressed(path, measurements=data)
    elif fmt == "mat5":
        savemat(path, {"measurements": data}, do_compression=True)
    elif fmt == "hdf5":
        hostile.mat73(
            path,
            lambda f: f.create_dataset("measurements", data=data, chunks=True, compression="gzip"),
        )
    else:  # tiff / png through OpenImageIO
        pixel = "float" if fmt == "tiff" else "uint8"
        pages = data if fmt == "tiff" else (data[:1] * 255).astype(np.uint8)
        spec = oiio.ImageSpec(5, 6, 1, pixel)
        out = oiio.ImageOutput.create(str(path.with_suffix(".tif" if fmt == "tiff" else ".png")))
        target = str(path.with_suffix(".tif" if fmt == "tiff" else ".png"))
        assert out.open(target, [spec] * len(pages))
        for i, page in enumerate(pages):
            if i:
                assert out.open(target, spec, "AppendSubimage")
            assert out.write_image(np.ascontiguousarray(page[..., None]))
        out.close()
        path = Path(target)
    return path.read_bytes()


@pytest.fixture(scope="module")
def seeds(tmp_path_factory) -> dict[str, bytes]:
    root = tmp_path_factory.mktemp("seeds")
    return {fmt: _file_bytes(fmt, root) for fmt in FORMATS}


FORMATS = ["npy", "npz", "mat5", "hdf5", "tiff", "png"]
mutations = st.lists(
    st.tuples(st.integers(min_value=0, max_value=1 << 16), st.integers(0, 255)), max_size=8
)


@pytest.mark.parametrize("fmt", FORMATS)
@settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(changes=mutations, cut=st.one_of(st.none(), st.integers(min_value=0, max_value=1 << 16)))
def test_mutated_files_give_an_array_or_one_input_problem(
    tmp_path: Path, seeds, fmt: str, changes, cut
) -> None:
    data = bytearray(seeds[fmt])
    for position, value in changes:
        data[position % len(data)] = value
    if cut is not None:
        data = data[: cut % (len(data) + 1)]
    path = tmp_path / "upload"
    path.write_bytes(bytes(data))
    tracemalloc.start()
    try:
        try:
            array = read_array(path, "measurements", max_elements=1 << 20)
            assert isinstance(array, np.ndarray) and array.size <= 1 << 20
        except InputProblem as exc:
            assert str(tmp_path) not in exc.detail
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 32 << 20
