"""The compiled-loop cache (engine.solvers.driver): one entry per kernel and shape however many
identical jobs a long-lived worker runs, a refusal for kernels built afresh per call, and a
bound on its size."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import engine
from engine.solvers import driver
from scenes import simulate_multi_exposure


def _step(state, data):
    return state + data, jnp.asarray(0.0), jnp.asarray(0.0)


def _x_of(state):
    return state


def test_identical_jobs_add_no_entries_after_the_first() -> None:
    capture = simulate_multi_exposure(blur_lengths_px=(3.0, 6.0), height=32, width=32, seed=0)
    spec = {"model": {"system": "multi_exposure", "blur_lengths_px": [3.0, 6.0]}}
    engine.reconstruct(spec, capture)
    after_first = len(driver._COMPILED)
    for _ in range(3):
        engine.reconstruct(spec, capture)
    assert len(driver._COMPILED) == after_first


def test_reuse_refuses_a_kernel_built_per_call() -> None:
    state, data = jnp.zeros(3), jnp.ones(3)
    with pytest.raises(ValueError, match=r"this x_of .* is built afresh per call"):
        driver.run_iterations("t", _step, lambda s: s, state, data, max_iter=2, reuse=True)

    def local_step(st, dt):
        return _step(st, dt)

    with pytest.raises(ValueError, match="this step"):
        driver.run_iterations("t", local_step, _x_of, state, data, max_iter=2, reuse=True)
    # without reuse nothing is cached, so a closure is fine
    before = len(driver._COMPILED)
    driver.run_iterations("t", local_step, _x_of, state, data, max_iter=2)
    assert len(driver._COMPILED) == before
    # a closure its cached factory marks is accepted
    marked = driver.stable_kernel(local_step)
    driver.run_iterations("t", marked, _x_of, state, data, max_iter=2, reuse=True)


def test_the_cache_keeps_at_most_max_compiled_loops(monkeypatch) -> None:
    monkeypatch.setattr(driver, "MAX_COMPILED", 2)
    for n in range(4):  # four shapes: four keys
        driver.run_iterations(
            "t", _step, _x_of, jnp.zeros(n + 1), jnp.ones(n + 1), max_iter=1, reuse=True
        )
    assert len(driver._COMPILED) <= 2


def test_gap_operators_are_pytrees_that_solvers_take_as_data() -> None:
    import jax
    import numpy as np

    from engine.operators.coded_exposure import CodedExposure
    from engine.operators.p2c2 import P2C2

    rng = np.random.default_rng(0)
    mask = jnp.asarray(rng.random((4, 6, 8)), jnp.float32)
    for op in (CodedExposure(mask, snapshots=2), P2C2(mask, snapshots=2, factor=2)):
        leaves, treedef = jax.tree_util.tree_flatten(op)
        again = jax.tree_util.tree_unflatten(treedef, leaves)
        assert type(again) is type(op) and again.in_shape == op.in_shape
        x = jnp.asarray(rng.random(op.in_shape), jnp.float32)
        np.testing.assert_allclose(
            jax.jit(lambda o, v: o.forward(v))(op, x), op.forward(x), rtol=1e-6
        )
    # the structure, not just the leaves' shapes, tells two operators apart
    same_leaves = [P2C2(mask, snapshots=2, factor=f) for f in (1, 2)]
    treedefs = {jax.tree_util.tree_structure(op) for op in same_leaves}
    assert len(treedefs) == 2


def test_a_loop_compiled_without_x64_is_not_reused_with_it() -> None:
    """A solver called before engine.runtime enabled x64 (a script calling it directly) compiled
    its loop with int32 counters; the same call afterwards must compile again, not fail."""
    state, data = jnp.zeros(3, jnp.float32), jnp.ones(3, jnp.float32)
    with jax.enable_x64(False):
        driver.run_iterations("t", _step, _x_of, state, data, max_iter=2, reuse=True)
    with jax.enable_x64(True):
        out, trace = driver.run_iterations("t", _step, _x_of, state, data, max_iter=2, reuse=True)
    assert trace.iterations == 2 and np.allclose(out, 2.0)


@pytest.mark.parametrize("generator", ["hadamard_scrambled", "rademacher"])
def test_a_new_single_pixel_capture_of_the_same_shape_compiles_nothing(generator: str) -> None:
    """Its weight candidates and its final fit share one PDHG loop, and a capture under new
    patterns (other seed, other scene) reuses that loop and the power iteration's."""
    from engine.operators.base import _power_iteration_jit
    from scenes import simulate_single_pixel

    def job(seed: int) -> None:
        capture = simulate_single_pixel(32, 32, ratio=0.25, generator=generator, seed=seed)
        gen = capture.pop("patterns_generator")  # its seed follows the capture's
        spec = {
            "model": {"system": "single_pixel", "image_shape": [32, 32], "patterns_generator": gen}
        }
        engine.reconstruct(spec, capture)

    job(1)
    loops, norms = len(driver._COMPILED), _power_iteration_jit._cache_size()
    job(2)
    assert len(driver._COMPILED) == loops
    assert _power_iteration_jit._cache_size() == norms


def _compiles_during(call) -> int:
    """How many XLA compilations `call()` set off (jax_log_compiles' messages)."""
    import logging

    seen = []

    class Count(logging.Handler):
        def emit(self, record) -> None:
            if record.getMessage().startswith("Finished XLA compilation"):
                seen.append(record)

    handler = Count(logging.WARNING)
    logger = logging.getLogger("jax")
    logger.addHandler(handler)
    try:
        with jax.log_compiles(True):
            call()
    finally:
        logger.removeHandler(handler)
    return len(seen)


def test_admm_compiles_once_for_operators_of_the_same_shapes() -> None:
    """ADMM takes the operator and the prior as data: a second problem under another matrix
    of the same shape compiles nothing (CS-MUVI builds a new flow operator every round)."""
    from engine.operators import Matrix
    from engine.priors import L1
    from engine.solvers import admm

    rng = np.random.default_rng(0)

    def solve(seed: int):
        matrix = np.random.default_rng(seed).standard_normal((24, 40)).astype(np.float32)
        y = jnp.asarray(matrix @ rng.standard_normal(40).astype(np.float32))
        return admm(Matrix(matrix), y, L1(0.01), max_iter=20)

    solve(1)
    assert _compiles_during(lambda: solve(2)) == 0


def test_the_offset_search_compiles_once_for_frames_of_the_same_shapes() -> None:
    """multi_exposure's offset search scores candidates with module-level jits that take the
    frames' spectra as arguments: frames of a second scene of the same shapes compile
    nothing (as closures over the spectra, every capture compiled them again)."""
    from engine.systems.multi_exposure_offsets import estimate_offsets
    from scenes.zoo_captures import motion_blurred

    lengths, offsets = (5.0, 9.0, 14.0), np.array([-2.0, 0.5, 1.5])

    def search(seed: int):
        image = np.random.default_rng(seed).random((64, 64))
        frames = motion_blurred(image, lengths, 30.0, offsets, crop=16).astype(np.float32)
        return estimate_offsets(jnp.asarray(frames), lengths, 30.0, np.float32)

    search(1)
    assert _compiles_during(lambda: search(2)) == 0
