"""Captures of zoo members for every system, each with its ground truth and its naive
baseline: what a lab would get from the capture without us.

Baselines (computed here in numpy, independent of the engine's solvers):
- coded_exposure: each pixel's snapshot divided by its code sum, held for every sub-frame;
- p2c2: that, bilinearly upsampled from the coarse sensor;
- flexible_voxels: the better of the static (full-resolution) and the fastest interpretation;
- coded_strobing: a conventional camera, each frame's sum divided by its open slots, held;
- multi_exposure: the best single-frame Tikhonov deconvolution, with its best weight (oracle),
  the scene past the frame's border unknown (not wrapped);
- cs_lds: frame-by-frame minimum-norm least squares (C wavelet-sparse, piecewise constant or
  DCT-sparse by the member's family; 20 s a capture at the bench's size, 2-7 s at the test's);
- single_pixel: minimum-norm least squares;
- structured_light: minimum-norm least squares along every ray.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from scenes import zoo
from scenes.zoo import Member

PEAK = 255.0


@dataclass
class Case:
    system: str
    member: Member
    model: dict
    arrays: dict[str, np.ndarray]
    truth: np.ndarray
    baseline_name: str
    baseline: np.ndarray | None
    recon: dict = field(default_factory=dict)


PSNR_CAP_DB = 60.0  # above this a result is exact for every purpose; gains stop counting


def psnr(x: np.ndarray, truth: np.ndarray) -> float:
    peak = float(np.max(np.abs(truth)))
    mse = float(np.mean((np.asarray(x, np.float64) - truth) ** 2))
    return min(PSNR_CAP_DB, 10 * np.log10(peak**2 / max(mse, 1e-30)))


def added_noise_sigma(c: Case) -> float:
    """The standard deviation of the noise zoo.add_noise put on a case's measurements (a
    fraction of their rms): the level a lab would give as recon.noise_sigma."""
    meas = c.arrays["measurements"].astype(np.float64)
    return c.member.noise * float(np.sqrt(np.mean(meas**2)))


def _rng(member: Member, salt: int) -> np.random.Generator:
    return np.random.default_rng([member.seed, salt])  # the codes: their own seed stream


def coded_exposure(member: Member, frames: int = 8, size: int = 48) -> Case:
    rng = _rng(member, 1)
    truth = zoo.video(member, frames, size, size) * PEAK
    mask = (rng.random((frames, size, size)) < 0.5).astype(np.float64)
    meas = zoo.add_noise((truth * mask).sum(0), member.noise, rng)
    code = mask.sum(0)
    held = np.where(code > 0, meas / np.maximum(code, 1), meas.mean() / frames)
    return Case(
        "coded_exposure",
        member,
        {"system": "coded_exposure"},
        {"measurements": meas[None].astype(np.float32), "mask": mask.astype(np.float32)},
        truth,
        "snapshot / code sum, held",
        np.repeat(held[None], frames, 0),
    )


def p2c2(member: Member, frames: int = 8, size: int = 64, factor: int = 2) -> Case:
    from scipy.ndimage import zoom

    rng = _rng(member, 2)
    truth = zoo.video(member, frames, size, size) * PEAK
    mask = (rng.random((frames, size, size)) < 0.5).astype(np.float64)
    coarse = size // factor
    meas = (truth * mask).sum(0).reshape(coarse, factor, coarse, factor).sum((1, 3))
    meas = zoo.add_noise(meas, member.noise, rng)
    code = mask.sum(0).reshape(coarse, factor, coarse, factor).sum((1, 3))
    level = meas / np.maximum(code, 1)
    up = zoom(level, factor, order=1, mode="nearest", grid_mode=True)
    return Case(
        "p2c2",
        member,
        {"system": "p2c2", "spatial_factor": factor},
        {"measurements": meas[None].astype(np.float32), "mask": mask.astype(np.float32)},
        truth,
        "coarse level bilinearly upsampled, held",
        np.repeat(up[None], frames, 0),
    )


def flexible_voxels(member: Member, frames: int = 1, block: int = 4, size: int = 64) -> Case:
    from engine.operators.flexible_voxels import multiresolution_order

    rng = _rng(member, 3)
    k = block * block
    truth = zoo.video(member, frames * k, size, size) * PEAK
    order = multiresolution_order(block)
    tiled = np.tile(order, (size // block, size // block))
    sub = truth.reshape(frames, k, size, size)
    meas = np.take_along_axis(sub, tiled[None, None], axis=1)[:, 0]
    meas = zoo.add_noise(meas, member.noise, rng)
    static = np.repeat(meas, k, axis=0)  # every pixel's one sample held for its frame
    fastest = _fastest_interpretation(meas, tiled, block)
    better = max((static, fastest), key=lambda v: psnr(v, truth))
    return Case(
        "flexible_voxels",
        member,
        {"system": "flexible_voxels", "block": block},
        {"measurements": meas.astype(np.float32)},
        truth,
        "better of the static and the fastest interpretation",
        better,
    )


def _fastest_interpretation(meas: np.ndarray, tiled: np.ndarray, block: int) -> np.ndarray:
    """Each sub-interval's samples (one per block) bilinearly spread over the frame."""
    from scipy.interpolate import griddata

    f, h, w = meas.shape
    k = block * block
    out = np.empty((f * k, h, w))
    yy, xx = np.mgrid[0:h, 0:w]
    for frame in range(f):
        for bin_ in range(k):
            pts = np.argwhere(tiled == bin_)
            vals = meas[frame][tiled == bin_]
            lin = griddata(pts, vals, (yy, xx), method="linear")
            near = griddata(pts, vals, (yy, xx), method="nearest")
            out[frame * k + bin_] = np.where(np.isnan(lin), near, lin)
    return out


def single_pixel(member: Member, size: int = 32, ratio: float = 0.16) -> Case:
    import jax.numpy as jnp

    from api_schemas.systems.single_pixel import PatternsGenerator
    from engine import runtime
    from scenes.single_pixel import _generated_operator

    runtime.configure()
    rng = _rng(member, 4)
    truth = zoo.image(member.family, size, size, np.random.default_rng(member.seed)) * PEAK
    m = round(ratio * size * size)
    gen = PatternsGenerator(type="hadamard_scrambled", seed=int(rng.integers(1 << 30)))
    op = _generated_operator(gen, (size, size), 1, m)
    y = np.asarray(op.forward(jnp.asarray(truth))) / op.scale
    y = zoo.add_noise(y, member.noise, rng)
    # rows of a scrambled Hadamard matrix are orthogonal with norm^2 N: min-norm LS = A^T y / N
    least_squares = np.asarray(op.adjoint(jnp.asarray(y))) / op.scale / (size * size)
    least_squares = least_squares.reshape(size, size)
    return Case(
        "single_pixel",
        member,
        {"system": "single_pixel", "image_shape": [size, size],
         "patterns_generator": gen.model_dump()},
        {"measurements": y.astype(np.float32)},
        truth,
        "minimum-norm least squares",
        least_squares,
    )  # fmt: skip


def _box_otf(shape, lengths, direction_deg: float, offsets) -> np.ndarray:
    """(K, H, W) transfer functions of boxes of the given lengths along the direction, each
    centred at its offset (px along the motion); numpy, as
    engine.operators.multi_exposure.box_otf."""
    fy = np.fft.fftfreq(shape[0])[:, None]
    fx = np.fft.fftfreq(shape[1])[None, :]
    theta = np.deg2rad(direction_deg)
    along = (fx * np.cos(theta) - fy * np.sin(theta))[None]
    lengths = np.asarray(lengths, float)[:, None, None]
    offsets = np.asarray(offsets, float)[:, None, None]
    return np.sinc(lengths * along) * np.exp(-2j * np.pi * offsets * along)


def motion_blurred(
    image: np.ndarray, lengths, direction_deg: float, offsets, crop: int
) -> np.ndarray:
    """Frames of `image` blurred by boxes of the given lengths along the direction, each
    shifted by its offset (px, along the motion), then cropped by `crop` on every side: the
    scene goes on past the frame's border (nothing wraps around)."""
    h, w = image.shape
    otf = _box_otf(image.shape, lengths, direction_deg, offsets)
    frames = np.real(np.fft.ifft2(np.fft.fft2(image)[None] * otf))
    return frames[:, crop : h - crop, crop : w - crop]


def _single_frame_baseline(frames, lengths, direction_deg, offsets, truth):
    """The best single-frame Tikhonov deconvolution (its true box and offset, the best weight
    chosen with the ground truth): what one frame gives at best. The scene goes on past the
    frame, so the frame is deconvolved on a canvas padded by the blur's reach whose padding
    is unknown, not data (conjugate gradients on the normal equations, numpy): a periodic
    deconvolution wraps one border onto the other and loses several dB there."""
    size = frames.shape[1:]
    pad = int(np.ceil(max(lengths) / 2 + np.max(np.abs(offsets)))) + 8
    canvas = (size[0] + 2 * pad, size[1] + 2 * pad)
    inside = (slice(pad, pad + size[0]), slice(pad, pad + size[1]))
    fy = np.fft.fftfreq(canvas[0])[:, None]
    fx = np.fft.fftfreq(canvas[1])[None, :]
    grad = 4 * np.sin(np.pi * fy) ** 2 + 4 * np.sin(np.pi * fx) ** 2
    best, best_score = None, -np.inf
    for k, otf in enumerate(_box_otf(canvas, lengths, direction_deg, offsets)):

        def blur_in(x, otf=otf):
            return np.real(np.fft.ifft2(np.fft.fft2(x) * otf))[inside]

        def blur_adjoint(y, otf=otf):
            full = np.zeros(canvas)
            full[inside] = y
            return np.real(np.fft.ifft2(np.fft.fft2(full) * np.conj(otf)))

        rhs = blur_adjoint(frames[k])
        x = np.pad(frames[k], pad, mode="reflect")
        for weight in np.geomspace(1.0, 1e-4, 13):  # warm-started from the smoother fit

            def normal(v, weight=weight):
                smooth = np.real(np.fft.ifft2(np.fft.fft2(v) * grad))
                return blur_adjoint(blur_in(v)) + weight * smooth

            x = _conjugate_gradients(normal, rhs, x, SINGLE_FRAME_CG_STEPS)
            score = psnr(x[inside], truth)
            if score > best_score:
                best, best_score = x[inside].copy(), score
    return best


SINGLE_FRAME_CG_STEPS = 30  # a warm start per weight; 60 or 150 moved the best PSNR by < 0.1 dB


def _conjugate_gradients(apply, rhs: np.ndarray, x: np.ndarray, steps: int) -> np.ndarray:
    r = rhs - apply(x)
    p = r.copy()
    rr = float(np.vdot(r, r))
    for _ in range(steps):
        if rr == 0.0:
            break
        q = apply(p)
        alpha = rr / float(np.vdot(p, q))
        x = x + alpha * p
        r = r - alpha * q
        rr, previous = float(np.vdot(r, r)), rr
        p = r + (rr / previous) * p
    return x


ALIGNMENTS = {"static": "centred", "translate": "start", "object": "start+offsets"}


def multi_exposure_offsets(member: Member, lengths, rng: np.random.Generator) -> np.ndarray:
    """The member's true box centres along the motion (px, mean zero), drawn from `rng` as
    multi_exposure draws them (rng = _rng(member, 5), first)."""
    alignment = ALIGNMENTS[member.motion]
    offsets = np.zeros(len(lengths))
    if alignment != "centred":  # each box runs from its exposure's start: centre at L_k / 2
        offsets = np.asarray(lengths) / 2
    if alignment == "start+offsets":
        offsets = offsets + rng.uniform(-3, 3, len(lengths))
    return offsets - offsets.mean()  # the truth: the scene at the mean of the box centres


def multi_exposure(
    member: Member,
    lengths=(5.0, 9.0, 14.0),
    size: int = 64,
    noise_floor: float = 0.005,
    with_baseline: bool = True,
) -> Case:
    """Frames of one scene with blur boxes: `centred` on a common point (registered), or
    starting where each frame's own exposure starts (how consecutive exposures of a moving
    object come off a sensor; the member's motion `translate`), and then also moved by up
    to 3 px between exposures (`object`). Still members are registered. Read noise is
    Gaussian, the longer frames brighter (brightness-normalised: the short ones noisier).
    with_baseline False leaves the baseline out (None): its weight sweep is most of the time."""
    rng = _rng(member, 5)
    margin = int(max(lengths)) + 8
    canvas = zoo.image(
        member.family, size + 2 * margin, size + 2 * margin, np.random.default_rng(member.seed)
    )
    truth = canvas[margin:-margin, margin:-margin] * PEAK
    offsets = multi_exposure_offsets(member, lengths, rng)
    frames = motion_blurred(canvas * PEAK, lengths, member.direction_deg, offsets, margin)
    lengths_arr = np.asarray(lengths)
    sigma = (max(member.noise, noise_floor) * PEAK) * lengths_arr.max() / lengths_arr
    frames = frames + rng.normal(0.0, 1.0, frames.shape) * sigma[:, None, None]
    return Case(
        "multi_exposure",
        member,
        {"system": "multi_exposure", "blur_lengths_px": list(lengths),
         "direction_deg": member.direction_deg},
        {"measurements": frames.astype(np.float32)},
        truth,
        "best single-frame Tikhonov deconvolution, best weight",
        _single_frame_baseline(frames, lengths, member.direction_deg, offsets, truth)
        if with_baseline else None,
    )  # fmt: skip


def structured_light(member: Member, depth: int = 32, size: int = 12, patterns: int = 8) -> Case:
    from scenes.structured_light import smoke_volume, stripe_patterns

    rng = _rng(member, 6)
    scene_rng = np.random.default_rng(member.seed)
    if member.family == "natural":  # smoke: compact puffs
        volume = smoke_volume(depth, size, size, scene_rng)[0]
    elif member.family == "shapes":  # slabs of constant density
        volume = np.zeros((depth, size, size))
        for _ in range(3):
            z0 = scene_rng.integers(0, depth - depth // 4)
            y0, x0 = scene_rng.integers(0, size // 2, 2)
            volume[z0 : z0 + depth // 6, y0 : y0 + size // 2, x0 : x0 + size // 2] = (
                scene_rng.uniform(0.3, 1.0)
            )
    else:  # a smooth, everywhere-positive field
        zz, yy, xx = np.mgrid[0:depth, 0:size, 0:size] / depth
        volume = 0.5 + 0.5 * np.cos(
            2 * np.pi * (zz * scene_rng.uniform(0.5, 2) + 0.3 * yy + 0.2 * xx)
        )
        volume *= np.exp(-(((zz - scene_rng.uniform(0.3, 0.7)) / 0.25) ** 2))
    codes = stripe_patterns(patterns, depth, rng)
    meas = np.einsum("kd,dhw->khw", codes, volume)
    meas = zoo.add_noise(meas, member.noise, rng)
    pinv = np.linalg.pinv(codes)
    least_squares = np.einsum("dk,khw->dhw", pinv, meas)
    return Case(
        "structured_light",
        member,
        {"system": "structured_light", "method": "auto"},
        {"measurements": meas.astype(np.float32), "patterns": codes.astype(np.float32)},
        volume,
        "minimum-norm least squares per ray",
        least_squares,
    )


LDS_KINDS = {"natural": "wavelet", "shapes": "blocks", "smooth": "dct"}


def cs_lds(member: Member, frames: int = 60, size: int = 64, compression: float = 20.0) -> Case:
    """A dynamic texture per zoo family (its observation matrix C wavelet-sparse, piecewise
    constant, or DCT-sparse; scenes.cs_lds) through generated +-1 matrices at 20x."""
    from api_schemas.systems.cs_lds import generate_matrices
    from scenes.cs_lds import simulate_cs_lds

    capture = simulate_cs_lds(
        frames=frames, height=size, width=size, compression=compression,
        kind=LDS_KINDS[member.family], seed=member.seed % (1 << 20),
        noise_rms=member.noise,
    )  # fmt: skip
    gen = capture["generator"]
    z = capture["measurements"].astype(np.float64)
    phi_c, phi_i = generate_matrices(gen, frames, z.shape[1], (size, size))
    naive = np.empty((frames, size * size))
    for t in range(frames):
        phi = np.concatenate([phi_c, phi_i[t]]).astype(np.float64)
        naive[t] = phi.T @ np.linalg.solve(phi @ phi.T, z[t])
    return Case(
        "cs_lds",
        member,
        {"system": "cs_lds", "frame_shape": [size, size], "matrices_generator": gen.model_dump()},
        {"measurements": capture["measurements"]},
        capture["ground_truth"].astype(np.float64),
        "frame-by-frame minimum-norm least squares",
        naive.reshape(frames, size, size),
    )


STROBING_HARMONICS = {"natural": 4, "shapes": 8, "smooth": 1}


def coded_strobing(
    member: Member, frames: int = 40, slots: int = 40, size: int = 8, slot_seconds=1 / 2000
) -> Case:
    """A periodic scene per zoo family: `smooth` one harmonic, `natural` four (amplitudes
    ~ 1/h), `shapes` eight (a sharp, pulse-like waveform); the period drawn per member
    between 2.5 and 6 ms, far faster than the 20 ms frames; random codes, half the slots
    open."""
    from scenes.coded_strobing import periodic_scene

    rng = _rng(member, 7)
    scene_rng = np.random.default_rng(member.seed)
    period = float(scene_rng.uniform(2.5e-3, 6e-3))
    n = frames * slots
    truth = (
        periodic_scene(
            n, size, size, slot_seconds, period, STROBING_HARMONICS[member.family], scene_rng
        )
        * PEAK
    )
    code = (rng.random(n) < 0.5).astype(np.float64)
    meas = (truth * code[:, None, None]).reshape(frames, slots, size, size).sum(1)
    meas = zoo.add_noise(meas, member.noise, rng)
    open_slots = np.maximum(code.reshape(frames, slots).sum(1), 1)
    held = np.repeat(meas / open_slots[:, None, None], slots, axis=0)
    return Case(
        "coded_strobing",
        member,
        {"system": "coded_strobing", "slots_per_frame": slots, "slot_seconds": slot_seconds,
         "period_seconds": period},
        {"measurements": meas.astype(np.float32), "code": code.astype(np.float32)},
        truth,
        "a conventional camera: each frame's sum over its open slots, held",
        held,
    )  # fmt: skip


MAKERS = {
    "coded_exposure": coded_exposure,
    "p2c2": p2c2,
    "flexible_voxels": flexible_voxels,
    "single_pixel": single_pixel,
    "multi_exposure": multi_exposure,
    "structured_light": structured_light,
    "coded_strobing": coded_strobing,
    "cs_lds": cs_lds,
}


def case(system: str, member: Member, **sizes) -> Case:
    return MAKERS[system](member, **sizes)
