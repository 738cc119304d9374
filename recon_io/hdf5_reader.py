"""Read one array from a MATLAB v7.3 (HDF5) file, following nothing out of the file.

HDF5 can point outside itself: a dataset's raw data may live in external files (read from any
path the server can read), a virtual dataset maps other files, an external link opens another
HDF5 file, a soft link may dangle or loop. All of those are refused from the file's metadata
before any data is read; so are filters the HDF5 library does not build in (they would load a
plugin), and datasets whose declared size is over the limit.
"""

from __future__ import annotations

import numpy as np

from api_schemas import InputProblem
from recon_io.declared import check_declared, pick_name

MAX_LINK_HOPS = 8
# deflate, shuffle, fletcher32, szip, nbit, scale-offset: the filters built into libhdf5
BUILTIN_FILTERS = {1, 2, 3, 4, 5, 6}


def _resolve(group, name: str, role: str, hops: int = 0):
    """The object `name` in `group`, through hard links and in-file soft links only."""
    import h5py

    obj = group
    parts = [p for p in name.split("/") if p]
    if name.startswith("/"):
        obj = group.file
    for i, part in enumerate(parts):
        if not isinstance(obj, h5py.Group):
            raise InputProblem(f"{role}: the HDF5 path {name!r} runs through a dataset.", role=role)
        link = obj.get(part, getlink=True)
        if isinstance(link, h5py.HardLink):
            obj = obj[part]
        elif isinstance(link, h5py.SoftLink):
            if hops >= MAX_LINK_HOPS:
                raise InputProblem(
                    f"{role}: the HDF5 soft link {name!r} loops or chains more than "
                    f"{MAX_LINK_HOPS} times; store the array itself.",
                    role=role,
                )
            obj = _resolve(obj, link.path, role, hops + 1)
        elif link is None:
            where = "/".join(parts[: i + 1])
            raise InputProblem(
                f"{role}: the HDF5 link {where!r} points to nothing in the file.",
                role=role,
            )
        else:
            raise InputProblem(
                f"{role}: the HDF5 file links {'/'.join(parts[: i + 1])!r} to another file; "
                "external links are refused: store the array itself in the file.",
                role=role,
            )
    return obj


def _check_dataset(dataset, role: str, max_elements: int) -> None:
    import h5py

    what = f"HDF5 dataset {dataset.name!r}"
    plist = dataset.id.get_create_plist()
    if plist.get_layout() == h5py.h5d.VIRTUAL:
        raise InputProblem(
            f"{role}: the {what} is a virtual dataset (its data lives in other files); "
            "virtual datasets are refused: store the array itself.",
            role=role,
        )
    if plist.get_external_count() > 0:
        raise InputProblem(
            f"{role}: the {what} keeps its data in external files; external storage is "
            "refused: store the array itself in the file.",
            role=role,
        )
    for i in range(plist.get_nfilters()):
        code = plist.get_filter(i)[0]
        if code not in BUILTIN_FILTERS:
            raise InputProblem(
                f"{role}: the {what} uses HDF5 filter {code}; only the built-in filters "
                "(deflate, shuffle, fletcher32, szip, n-bit, scale-offset) are read.",
                role=role,
            )
    check_declared(role, tuple(dataset.shape or ()), dataset.dtype, max_elements, what)


def read_hdf5(path, role: str, max_elements: int, key: str | None = None) -> np.ndarray:
    import h5py

    with h5py.File(path, "r", locking=False) as f:
        names = [n for n in f.keys() if not n.startswith("#")]  # '#refs#': MATLAB's own
        name = pick_name(names, role, ".mat (v7.3) file", key)
        obj = _resolve(f, name, role)
        if not isinstance(obj, h5py.Dataset):
            raise InputProblem(
                f"{role}: {name!r} in the .mat (v7.3) file is a group, not an array.", role=role
            )
        _check_dataset(obj, role, max_elements)
        data = obj[()]
    # MATLAB writes column-major; h5py shows the axes reversed. Undo it so v7.3 and v5 agree.
    return np.ascontiguousarray(np.transpose(data))
