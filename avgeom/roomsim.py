"""Microphone signals of a source in a shoebox room, simulated with pyroomacoustics (image source method).

Positions are in the rig's world frame (metres); the room is the box (lo, hi) in that frame, so the
simulator's own frame (a corner at the origin) never leaks out. Used by the acoustic tests and benchmarks
and usable for synthetic data. Needs pyroomacoustics (``pip install pyroomacoustics``, or the `sim`
extra), imported only when `simulate` is called.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._checks import check_rate
from .tdoa import SPEED_OF_SOUND

MAX_ORDER = 40
"""Cap on the image-source order for reverberant rooms (inverse Sabine asks up to ~60 at RT60 0.6 s)."""


def simulate(
    signal: Any,
    source: Any,
    mic_positions: Any,
    fs: float,
    room: tuple[Any, Any] | None = None,
    rt60: float = 0.0,
    snr_db: float | None = None,
    seed: int = 0,
    c: float = SPEED_OF_SOUND,
) -> np.ndarray:
    """Signals (M, S) float32 heard by mics (M, 3) from `signal` (S,) played at `source` (3,).

    `room` (lo (3,), hi (3,)) world metres: the shoebox's walls; None is the AV16.3 rig's room
    (`load_rig("av16.3").room_box`, 3.6 x 9.321 x 2.4 m).

    `rt60` 0 is anechoic (direct path only); otherwise wall absorption and image-source order come from
    Sabine's formula (order capped at `MAX_ORDER`). `snr_db` adds independent white Gaussian noise to each
    channel at that ratio to the mean signal power, drawn from `seed`. Sound travels at `c` m/s (the
    paper's 340 by default, where pyroomacoustics would take 343), so a model with the same `c` is exact
    up to the simulator's fractional-delay filters. The output keeps the simulator's
    constant delay of its fractional-delay filters (the same on every channel) and is cut to S samples.
    """
    try:
        import pyroomacoustics as pra  # imported here: only simulations need it
    except ImportError:
        raise ImportError("avgeom.roomsim.simulate needs pyroomacoustics: pip install pyroomacoustics") from None
    check_rate(fs, "fs")
    check_rate(c, "c")
    if room is None:
        from .rig import load_rig

        room = load_rig("av16.3").room_box
        assert room is not None
    lo, hi = (np.asarray(b, dtype=np.float64) for b in room)
    src = np.asarray(source, dtype=np.float64).reshape(3)
    mics = np.asarray(mic_positions, dtype=np.float64)
    x = np.asarray(signal, dtype=np.float64).reshape(-1)
    for name, p in (("source", src[None]), ("mic_positions", mics)):
        if not ((p > lo) & (p < hi)).all():
            raise ValueError(f"{name}: expected positions inside the room box {lo.tolist()} ... {hi.tolist()}")
    dims = hi - lo
    if rt60 > 0:
        absorption, order = pra.inverse_sabine(rt60, dims)
        shoebox = pra.ShoeBox(dims, fs=fs, materials=pra.Material(absorption), max_order=min(order, MAX_ORDER))
    else:
        shoebox = pra.ShoeBox(dims, fs=fs, max_order=0)
    shoebox.set_sound_speed(c)
    shoebox.add_source(src - lo, signal=x)
    shoebox.add_microphone_array(pra.MicrophoneArray((mics - lo).T, fs))
    shoebox.simulate()
    out = shoebox.mic_array.signals[:, : x.size]
    if snr_db is not None:
        rng = np.random.default_rng(seed)
        power = np.mean(out**2) / 10 ** (snr_db / 10)
        out = out + rng.standard_normal(out.shape) * np.sqrt(power)
    return out.astype(np.float32)
