"""From coherence back to the world: peaks of a GCF, sources localised on a grid, directions of arrival,
and the gradient refinement of a peak.

- `PointGrid`: world points (..., 3) (a `room_grid` lattice, say) with their GCF operator, built once.
- `top_peaks`: the k highest values of a field over points, each at least `min_separation` metres from
  the ones before (greedy non-maximum suppression), for several talkers.
- `localize`: GCC-PHAT frames and a grid (a `PointGrid`, or a camera's `MapGrid`) -> points with scores;
  `map_peak` gives a map's peak as a pixel and a depth, for a camera.
- `doa`: azimuth and elevation seen from one array (far field), by steered response power over directions.
- `refine`: gradient ascent of the fractional GCF (`gcf_at`) from a grid peak. Its basin, measured on the
  AV16.3 arrays (benchmarks/bench_localize.py, docs/acoustics.md) is a few centimetres.

Scores are GCF values: the mean over pairs of the GCC-PHAT (1.0 for a perfectly coherent source).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Generic

import torch

from ._checks import check_rate
from ._convert import Array, as_tensor, device_of, returns_input_kind
from .acoustics import AcousticSetup
from .gcf import GCFOperator, gcf_at, gcf_fractional
from .maps import MapGrid
from .mics import checked_pairs
from .tdoa import SPEED_OF_SOUND


class PointGrid:
    """World points (..., 3) metres and their `GCFOperator` for one `AcousticSetup`, built once.

    Points outside the setup's source box (or not finite) are masked: their GCF is 0. Calling the grid on
    GCC frames (T, P, width) gives the GCF (T, ...) in the GCC's kind.

    >>> from avgeom import load_rig, room_grid
    >>> rig = load_rig("av16.3")
    >>> grid = PointGrid(room_grid(*rig.source_box, step=0.2), AcousticSetup.from_rig(rig))
    >>> tuple(grid.points.shape)
    (18, 46, 8, 3)
    """

    def __init__(self, points: Any, setup: AcousticSetup) -> None:
        self.points = as_tensor(points, "points", torch.float64)
        if self.points.ndim < 1 or self.points.shape[-1] != 3:
            raise ValueError(f"points: expected shape (..., 3), got {tuple(self.points.shape)}")
        self.setup = setup
        self.mask = setup.mask(self.points)
        self.operator = GCFOperator(setup.lag_index(self.points, dtype=torch.int16), setup.width, self.mask)

    @returns_input_kind
    def __call__(self, gcc: Any) -> Any:
        return self.operator(as_tensor(gcc, "gcc"))


@dataclass(frozen=True)
class Peaks(Generic[Array]):
    """The k best points (..., k, 3) metres, their scores (..., k) and flat indices (..., k) into the grid,
    descending by score; numpy or torch as the function was given."""

    points: Array
    scores: Array
    index: Array


@returns_input_kind
def top_peaks(values: Any, points: Any, k: int = 1, min_separation: float = 0.0) -> Any:
    """The `k` highest `values` (..., N) over `points` (N, 3), each at least `min_separation` metres from
    every higher one chosen (greedy non-maximum suppression): `Peaks` with (..., k) scores.

    When fewer than k points lie far enough apart, the remaining slots repeat the last peak found with
    score -inf. `min_separation` 0 gives a plain top-k.

    >>> import numpy as np
    >>> pts = np.array([[0.0, 0, 0], [0.05, 0, 0], [1.0, 0, 0]])
    >>> top_peaks(np.array([0.9, 0.8, 0.5]), pts, k=2, min_separation=0.3).index
    array([0, 2])
    """
    v = as_tensor(values, "values", torch.float64)
    p = as_tensor(points, "points", torch.float64, v.device).reshape(-1, 3)
    if v.shape[-1:] != p.shape[:1]:
        raise ValueError(f"values, points: expected (..., N) and (N, 3), got {tuple(v.shape)} and {tuple(p.shape)}")
    if not (isinstance(k, int) and k >= 1) or not (min_separation >= 0 and math.isfinite(min_separation)):
        raise ValueError(f"k, min_separation: expected an integer >= 1 and a distance >= 0, got {k!r}, "
                         f"{min_separation!r}")
    if p.shape[0] == 0:
        raise ValueError("points: no points to search")
    flat = v.reshape(-1, p.shape[0]).clone()
    index = torch.empty(flat.shape[0], k, dtype=torch.int64, device=v.device)
    scores = torch.empty(flat.shape[0], k, dtype=torch.float64, device=v.device)
    for j in range(k):
        best, at = flat.max(dim=1)
        index[:, j], scores[:, j] = at, best
        near = (p[None] - p[at][:, None]).norm(dim=-1) < max(min_separation, 1e-12)  # (B, N)
        flat = flat.masked_fill(near, -math.inf)
    shape = (*v.shape[:-1], k)
    return Peaks(p[index].reshape(*shape, 3), scores.reshape(shape), index.reshape(shape))


@returns_input_kind
def localize(gcc: Any, grid: PointGrid | MapGrid, k: int = 1, min_separation: float = 0.3,
             average: bool = True) -> Any:
    """Sources from GCC-PHAT frames (T, P, width) over a grid's points: `Peaks` of the GCF.

    With `average` (default) the GCF is averaged over the T frames first (one set of k peaks, points
    (k, 3)); otherwise each frame gets its own (T, k, 3). For a `MapGrid` the points are its camera's
    back-projected pixels at every depth. `min_separation` (metres) keeps several talkers apart; the GCF
    of one talker is elongated along the range from the arrays (on AV16.3, a second maximum about 0.35 m
    behind a talker 1 m away), so use a radius above that, e.g. 0.6 m, to keep one peak per talker.

    >>> import numpy as np
    >>> from avgeom import load_rig, room_grid
    >>> rig = load_rig("av16.3"); setup = AcousticSetup.from_rig(rig)
    >>> grid = PointGrid(room_grid(*rig.source_box, step=0.2), setup)
    >>> source = grid.points[5, 20, 3].numpy()  # a GCC that peaks at this point's delays on every pair:
    >>> gcc = np.zeros((1, 120, setup.width)); gcc[0, np.arange(120), setup.lag_index(source)] = 1.0
    >>> found = localize(gcc, grid)
    >>> bool(np.allclose(found.points[0], source)), float(found.scores[0])
    (True, 1.0)
    """
    g = as_tensor(gcc, "gcc")
    field = grid.operator(g, torch.float64)  # (T, ...)
    if average:
        field = field.mean(0)
    values = field.reshape(*field.shape[: 0 if average else 1], -1)
    return top_peaks(values, grid.points.reshape(-1, 3).to(values.device), k, min_separation)


@returns_input_kind
def map_peak(maps: Any, uv: Any, depths: Any) -> Any:
    """The peak of maps (D, ny, nx) over a pixel grid (ny, nx, 2) at depths (D,): (pixel (2,), depth,
    score) as a tuple of arrays (the depth and score 0-d); `Camera.backproject(pixel, depth)` gives the
    world point.

    >>> import numpy as np
    >>> m = np.zeros((2, 2, 3)); m[1, 0, 2] = 0.7
    >>> uv = np.stack(np.meshgrid([0.0, 3.0, 6.0], [0.0, 3.0]), axis=-1)
    >>> map_peak(m, uv, np.array([1.0, 2.0]))
    (array([6., 0.]), array(2.), array(0.7))
    """
    m = as_tensor(maps, "maps")
    grid = as_tensor(uv, "uv", torch.float64, m.device)
    d = as_tensor(depths, "depths", torch.float64, m.device)
    if m.ndim != 3 or grid.shape != (*m.shape[1:], 2) or d.shape != m.shape[:1]:
        raise ValueError(f"maps, uv, depths: expected (D, ny, nx), (ny, nx, 2) and (D,), got {tuple(m.shape)}, "
                         f"{tuple(grid.shape)} and {tuple(d.shape)}")
    best = int(m.reshape(-1).argmax())
    k, rc = divmod(best, m.shape[1] * m.shape[2])
    return grid.reshape(-1, 2)[rc], d[k], m.reshape(-1)[best].to(torch.float64)


def direction_grid(azimuth_step: float = math.radians(1.0), elevation_step: float = math.radians(5.0),
                   max_elevation: float = math.radians(85.0)) -> torch.Tensor:
    """Unit directions (n_el, n_az, 3) on a grid of azimuth [-pi, pi) (from +x towards +y) and elevation
    [-max, +max] (from the xy plane towards +z), float64."""
    az = torch.arange(-math.pi, math.pi - 1e-12, azimuth_step, dtype=torch.float64)
    n_el = 2 * round(max_elevation / elevation_step) + 1
    el = torch.linspace(-max_elevation, max_elevation, n_el, dtype=torch.float64)
    E, A = torch.meshgrid(el, az, indexing="ij")
    return torch.stack([E.cos() * A.cos(), E.cos() * A.sin(), E.sin()], dim=-1)


@returns_input_kind
def doa(gcc: Any, mic_positions: Any, lag_rate: float, pairs: Any = None, c: float = SPEED_OF_SOUND,
        directions: Any = None) -> Any:
    """Direction of arrival (azimuth, elevation) radians of the strongest far-field source, seen from the
    centre of the array `mic_positions` (M, 3) metres, by steered response power: the fractional GCF of
    GCC frames (T, P, L) (lags at `lag_rate` Hz, pairs (P, 2), all i < j by default) averaged over the
    frames, over `directions` (..., 3) (default `direction_grid()`, 1 deg x 5 deg). A planar array
    (AV16.3's circles) cannot tell up from down: its elevation is given as >= 0.

    Far field: a source in unit direction u is heard at mic m earlier by m . u / c, so
    tau_ij = -(m_i - m_j) . u / c.
    """
    lag_rate, c = check_rate(lag_rate, "lag_rate"), check_rate(c, "c")
    device = device_of(gcc, mic_positions, directions)
    g = as_tensor(gcc, "gcc", device=device)
    m = as_tensor(mic_positions, "mic_positions", torch.float64, device)
    u = direction_grid() if directions is None else as_tensor(directions, "directions", torch.float64)
    u = u.to(device)
    p = checked_pairs(pairs, m.shape[0]).to(device)
    if g.ndim != 3 or g.shape[1] != p.shape[0] or g.shape[-1] % 2 == 0:
        raise ValueError(f"gcc: expected shape (T, {p.shape[0]}, 2 max_lag + 1), got {tuple(g.shape)}")
    baseline = m[p[:, 0]] - m[p[:, 1]]  # (P, 3)
    position = -(u @ baseline.T) / c * lag_rate + (g.shape[-1] - 1) / 2
    power = gcf_fractional(g.to(torch.float64), position).mean(0).reshape(-1)
    best = u.reshape(-1, 3)[int(power.argmax())]
    planar = bool(torch.linalg.matrix_rank(m - m.mean(0)) < 3)
    azimuth = torch.atan2(best[1], best[0])
    elevation = torch.asin(best[2].clamp(-1, 1))
    return azimuth, elevation.abs() if planar else elevation


def refine(gcc: Any, start: Any, mic_positions: Any, lag_rate: float, pairs: Any = None,
           c: float = SPEED_OF_SOUND, steps: int = 400, lr: float = 0.01, decay: float = 0.99) -> Any:
    """Refine a source position from `start` (3,) metres (a grid peak) by gradient ascent (Adam, step
    `lr` metres shrinking by `decay` each of `steps` steps) of the fractional GCF (`gcf_at`, cubic) of GCC
    frames (T, P, L) at `lag_rate` Hz, averaged over the frames. Returns the refined point (3,) in the
    kind of the arguments.

    The basin is small: the GCF of a broadband source has narrow peaks with side lobes. Measured on the
    AV16.3 arrays (white noise, 20 dB SNR, 4 frames, 64 kHz lag rate; benchmarks/bench_localize.py):
    of 20 starts (5 sources x 4 directions) 2 cm off, 90 % end within 5 mm of the source; 5 cm off 60 %;
    10 cm off 20 %; 14 cm off 10 %; 27 cm off 30 %. Start from the peak of a fine grid (a 2-3 cm lattice
    around a coarse peak).
    """
    to_numpy = not any(isinstance(a, torch.Tensor) for a in (gcc, start, mic_positions))
    device = device_of(gcc, start, mic_positions)
    g = as_tensor(gcc, "gcc", torch.float64, device)
    m = as_tensor(mic_positions, "mic_positions", torch.float64, device)
    p = as_tensor(start, "start", torch.float64, device).detach().reshape(3).clone().requires_grad_(True)
    optimiser = torch.optim.Adam([p], lr=lr)
    schedule = torch.optim.lr_scheduler.ExponentialLR(optimiser, decay)
    for _ in range(steps):
        optimiser.zero_grad()
        loss = -gcf_at(g, p, m, lag_rate, pairs, c).mean()
        loss.backward()
        optimiser.step()
        schedule.step()
    out = p.detach()
    return out.cpu().numpy() if to_numpy else out

