"""The scene zoo: many families of scenes and motions, each drawn with many seeds, so a system
is checked on captures it was not tuned on.

A member is (family, motion, speed, direction, noise, seed). Families:
- `natural`: crops of scikit-image's bundled photographs (textures, text, objects), grey,
- `shapes`: piecewise-constant rectangles and discs,
- `smooth`: a few low-frequency waves and blobs,
- `recorded` (asked for by name, where the data are present): crops of the SCI benchmark
  videos (../shared/data/sci) in their own recorded motion, for the video systems.
Motions: `translate` (the whole view pans), `object` (a disc of one family crosses a still
background of another), `static`; speeds in px per frame, sub-pixel included, any direction.
Noise is Gaussian, a fraction (0 to 2 %) of the capture's rms, added by each capture maker.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

FAMILIES = ("natural", "shapes", "smooth")
MOTIONS = ("translate", "object", "static")
# bundled with scikit-image (no download): photographs, textures, text
NATURAL_IMAGES = (
    "camera", "moon", "coins", "brick", "grass", "gravel", "text", "page", "clock", "cell",
    "astronaut", "chelsea", "coffee", "rocket", "immunohistochemistry",
)  # fmt: skip


@dataclass(frozen=True)
class Member:
    family: str
    motion: str
    speed: float  # px per frame
    direction_deg: float
    noise: float  # Gaussian noise, fraction of the capture's rms
    seed: int

    def label(self) -> str:
        if self.family == "recorded":  # its own motion: speed and direction do not apply
            return f"recorded/n{self.noise:g}/s{self.seed}"
        return (
            f"{self.family}/{self.motion}/v{self.speed:g}@{self.direction_deg:g}"
            f"/n{self.noise:g}/s{self.seed}"
        )


@cache
def _photo(name: str) -> np.ndarray:
    import skimage.data
    from skimage.color import rgb2gray

    image = getattr(skimage.data, name)()
    if image.ndim == 3:
        image = rgb2gray(image[..., :3])
    image = image.astype(np.float64)
    return (image - image.min()) / max(np.ptp(image), 1e-12)


def natural_image(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    photo = _photo(NATURAL_IMAGES[rng.integers(len(NATURAL_IMAGES))])
    zoom = rng.choice([1, 2])  # 2: a coarser view, the texture twice as fine
    ph, pw = photo.shape[0] // zoom, photo.shape[1] // zoom
    photo = photo[: ph * zoom, : pw * zoom].reshape(ph, zoom, pw, zoom).mean((1, 3))
    if ph < h or pw < w:
        photo = np.pad(photo, ((0, max(0, h - ph)), (0, max(0, w - pw))), mode="reflect")
    y = rng.integers(0, photo.shape[0] - h + 1)
    x = rng.integers(0, photo.shape[1] - w + 1)
    crop = photo[y : y + h, x : x + w]
    return 0.1 + 0.8 * (crop - crop.min()) / max(np.ptp(crop), 1e-12)


def shapes_image(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    image = np.full((h, w), rng.uniform(0.1, 0.5))
    yy, xx = np.mgrid[0:h, 0:w]
    for _ in range(rng.integers(4, 9)):
        value = rng.uniform(0.1, 0.9)
        cy, cx = rng.uniform(0, h), rng.uniform(0, w)
        size = rng.uniform(0.08, 0.3) * min(h, w)
        if rng.random() < 0.5:
            inside = (abs(yy - cy) < size) & (abs(xx - cx) < size * rng.uniform(0.5, 2))
        else:
            inside = (yy - cy) ** 2 + (xx - cx) ** 2 < size**2
        image[inside] = value
    return image


def smooth_image(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w] / max(h, w)
    image = np.zeros((h, w))
    for _ in range(4):
        fy, fx = rng.uniform(-3, 3, 2)
        image += rng.uniform(0.5, 1) * np.cos(2 * np.pi * (fy * yy + fx * xx) + rng.uniform(0, 6))
    return 0.15 + 0.7 * (image - image.min()) / max(np.ptp(image), 1e-12)


IMAGE_MAKERS = {"natural": natural_image, "shapes": shapes_image, "smooth": smooth_image}


def image(family: str, h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    return IMAGE_MAKERS[family](h, w, rng)


RECORDED_SCENES = ("drop40", "runner40", "traffic48")


def recorded_available() -> bool:
    """The SCI benchmark videos (../shared/data/sci or $RECON_SCI_DATA) are on this machine."""
    from bench.sci_data import sci_data_dir

    return all((sci_data_dir() / f"{s}_cacti.mat").is_file() for s in RECORDED_SCENES)


def recorded_video(member: Member, frames: int, h: int, w: int) -> np.ndarray:
    """(frames, H, W) in [0, 1]: a crop of one recorded SCI video, in its own motion (the
    member's motion, speed and direction do not apply), from a drawn start frame and place."""
    from bench.sci_data import load_scene

    rng = np.random.default_rng(member.seed)
    orig = load_scene(RECORDED_SCENES[rng.integers(len(RECORDED_SCENES))])["orig"]
    start = rng.integers(0, orig.shape[0] - frames + 1)
    y = rng.integers(0, orig.shape[1] - h + 1)
    x = rng.integers(0, orig.shape[2] - w + 1)
    crop = orig[start : start + frames, y : y + h, x : x + w].astype(np.float64) / 255.0
    return 0.05 + 0.9 * crop


def video(member: Member, frames: int, h: int, w: int) -> np.ndarray:
    """(frames, H, W) in [0, 1]."""
    from scipy.ndimage import shift

    if member.family == "recorded":
        return recorded_video(member, frames, h, w)
    rng = np.random.default_rng(member.seed)
    angle = np.deg2rad(member.direction_deg)
    vy, vx = member.speed * np.sin(angle), member.speed * np.cos(angle)
    travel = int(np.ceil(member.speed * frames)) + 4
    if member.motion == "static":
        still = image(member.family, h, w, rng)
        return np.repeat(still[None], frames, axis=0)
    if member.motion == "translate":
        canvas = image(member.family, h + 2 * travel, w + 2 * travel, rng)
        out = np.empty((frames, h, w))
        for t in range(frames):
            moved = shift(canvas, (vy * t, vx * t), order=3, mode="nearest")
            out[t] = moved[travel : travel + h, travel : travel + w]
        return np.clip(out, 0.0, 1.0)
    # object: a disc with its own texture crosses a still background of another family
    background = image(member.family, h, w, rng)
    other = FAMILIES[(FAMILIES.index(member.family) + 1) % len(FAMILIES)]
    pattern = image(other, h + 2 * travel, w + 2 * travel, rng)
    yy, xx = np.mgrid[0:h, 0:w]
    radius = min(h, w) / 5
    cy0 = h / 2 - vy * frames / 2
    cx0 = w / 2 - vx * frames / 2
    out = np.empty((frames, h, w))
    for t in range(frames):
        cy, cx = cy0 + vy * t, cx0 + vx * t
        disc = (yy - cy) ** 2 + (xx - cx) ** 2 <= radius**2
        moved = shift(pattern, (vy * t, vx * t), order=3, mode="nearest")
        out[t] = np.where(disc, moved[travel : travel + h, travel : travel + w], background)
    return np.clip(out, 0.0, 1.0)


def add_noise(values: np.ndarray, fraction: float, rng: np.random.Generator) -> np.ndarray:
    if fraction <= 0:
        return values
    rms = np.sqrt(np.mean(values.astype(np.float64) ** 2))
    return values + rng.normal(0.0, fraction * rms, values.shape)


def sample(
    count: int,
    seed: int = 0,
    motions: tuple[str, ...] = MOTIONS,
    speeds: tuple[float, ...] = (0.4, 1.0, 2.0),
    noises: tuple[float, ...] = (0.0, 0.01, 0.02),
    families: tuple[str, ...] = FAMILIES,
) -> list[Member]:
    """`count` members that cycle through every family and motion, with drawn speeds,
    directions, noise levels and seeds (the same `seed`, the same sample). families may also
    name `recorded` (crops of the SCI benchmark videos in their own motion: video systems only,
    where recorded_available())."""
    rng = np.random.default_rng(seed)
    members = []
    for i in range(count):
        family = families[i % len(families)]
        motion = motions[(i // len(families)) % len(motions)]
        members.append(
            Member(
                family=family,
                motion=motion,
                speed=0.0 if motion == "static" else float(rng.choice(speeds)),
                direction_deg=float(rng.choice([0, 30, 90, 135, 200, 270, 315])),
                noise=float(rng.choice(noises)),
                seed=int(rng.integers(1 << 30)),
            )
        )
    return members
