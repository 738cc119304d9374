"""Every input format reads back the array that was written, and bad files get one sentence."""

from pathlib import Path

import h5py
import numpy as np
import OpenImageIO as oiio
import pytest
from scipy.io import savemat

from api_schemas import InputProblem
from recon_io import read_array

STACK = np.random.default_rng(0).random((3, 5, 7)).astype(np.float32)


def _write_oiio(path: Path, pages: np.ndarray, fmt: str) -> None:
    spec = oiio.ImageSpec(pages.shape[2], pages.shape[1], 1, fmt)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), [spec] * len(pages))
    for i, page in enumerate(pages):
        if i:
            assert out.open(str(path), spec, "AppendSubimage")
        assert out.write_image(np.ascontiguousarray(page[..., None]))
    out.close()


def _write_mat73(path: Path, name: str, array: np.ndarray) -> None:
    """As MATLAB's -v7.3 does: a 512-byte text header, then HDF5 holding the array column-major."""
    with h5py.File(path, "w", userblock_size=512) as f:
        f.create_dataset(name, data=np.transpose(array))
    with path.open("r+b") as f:
        f.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: test HDF5 schema 1.00 .")


def test_npy(tmp_path: Path) -> None:
    np.save(tmp_path / "a.npy", STACK)
    np.testing.assert_array_equal(read_array(tmp_path / "a.npy", "mask"), STACK)


def test_npz_by_role_name_or_single_array(tmp_path: Path) -> None:
    np.savez(tmp_path / "two.npz", mask=STACK, other=STACK * 2)
    np.testing.assert_array_equal(read_array(tmp_path / "two.npz", "mask"), STACK)
    np.savez(tmp_path / "one.npz", anything=STACK)
    np.testing.assert_array_equal(read_array(tmp_path / "one.npz", "mask"), STACK)
    with pytest.raises(InputProblem, match="holds 2 arrays"):
        read_array(tmp_path / "two.npz", "measurements")


def test_mat_v5_and_v73_agree(tmp_path: Path) -> None:
    savemat(tmp_path / "v5.mat", {"mask": STACK})
    _write_mat73(tmp_path / "v73.mat", "mask", STACK)
    np.testing.assert_array_equal(read_array(tmp_path / "v5.mat", "mask"), STACK)
    np.testing.assert_array_equal(read_array(tmp_path / "v73.mat", "mask"), STACK)


@pytest.mark.parametrize(
    ("suffix", "fmt", "dtype"),
    [
        (".tif", "float", np.float32),
        (".tif", "uint16", np.uint16),
        (".exr", "float", np.float32),
        (".exr", "half", np.float16),
    ],
)
def test_image_stacks_pages_are_the_first_axis(tmp_path: Path, suffix, fmt, dtype) -> None:
    pages = (STACK * 1000).astype(dtype) if dtype == np.uint16 else STACK.astype(dtype)
    path = tmp_path / f"stack{suffix}"
    _write_oiio(path, pages, fmt)
    read = read_array(path, "measurements")
    assert read.shape == (3, 5, 7) and read.dtype == dtype
    np.testing.assert_array_equal(read, pages)


def test_png_single_page(tmp_path: Path) -> None:
    page = (STACK[:1] * 255).astype(np.uint8)
    _write_oiio(tmp_path / "a.png", page, "uint8")
    np.testing.assert_array_equal(read_array(tmp_path / "a.png", "measurements"), page)


def test_colour_images_are_refused(tmp_path: Path) -> None:
    spec = oiio.ImageSpec(4, 4, 3, "uint8")
    out = oiio.ImageOutput.create(str(tmp_path / "rgb.png"))
    out.open(str(tmp_path / "rgb.png"), spec)
    out.write_image(np.zeros((4, 4, 3), np.uint8))
    out.close()
    with pytest.raises(InputProblem, match="3 channels; send single-channel"):
        read_array(tmp_path / "rgb.png", "mask")


def test_declared_image_size_over_the_limit_is_refused_before_decoding(tmp_path: Path) -> None:
    _write_oiio(tmp_path / "big.tif", STACK, "float")
    with pytest.raises(InputProblem, match="over the limit of 50"):
        read_array(tmp_path / "big.tif", "mask", max_elements=50)


def test_unknown_bytes_are_not_an_array(tmp_path: Path) -> None:
    (tmp_path / "x.bin").write_bytes(b"hello, this is not an array at all")
    with pytest.raises(InputProblem, match=r"mask is not a readable array: send \.npy"):
        read_array(tmp_path / "x.bin", "mask")


def test_truncated_npy_is_refused(tmp_path: Path) -> None:
    np.save(tmp_path / "a.npy", STACK)
    data = (tmp_path / "a.npy").read_bytes()
    (tmp_path / "a.npy").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputProblem, match=r"declares shape .* but holds 146 bytes"):
        read_array(tmp_path / "a.npy", "mask")


def test_pickled_object_arrays_are_refused(tmp_path: Path) -> None:
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(InputProblem, match="declares dtype object, which is not a real number"):
        read_array(tmp_path / "obj.npy", "mask")


def test_a_key_names_the_array_in_npz_mat_and_hdf5_files(tmp_path: Path) -> None:
    np.savez(tmp_path / "two.npz", meas=STACK, mask=STACK * 2)
    savemat(tmp_path / "two.mat", {"meas": STACK, "mask": STACK * 2})
    _write_mat73(tmp_path / "two73.mat", "meas", STACK)
    for name in ("two.npz", "two.mat", "two73.mat"):
        np.testing.assert_array_equal(
            read_array(tmp_path / name, "measurements", key="meas"), STACK
        )
        with pytest.raises(InputProblem, match="has no array 'orig'; it holds"):
            read_array(tmp_path / name, "measurements", key="orig")
    np.save(tmp_path / "one.npy", STACK)
    with pytest.raises(InputProblem, match="holds one array; leave the key out"):
        read_array(tmp_path / "one.npy", "measurements", key="meas")
