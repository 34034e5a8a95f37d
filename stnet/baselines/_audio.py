"""The loop the audio-only baselines share: one estimate per video frame from the audio ending at it."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import torch

from avgeom import GCCStream

from ..data import Sequence
from ..tracks import Track


def newest_audio_frames(sequence: Sequence, cam: str, stream: GCCStream, history: int) -> Iterator[int | None]:
    """Per video frame of `cam`, push the audio up to its time into `stream` and yield the newest complete
    audio frame ending there, or None where the recording has no `history` audio frames ending there."""
    framing, fed = stream.framing, 0
    for t in sequence.frame_times(cam):
        newest = framing.audio_frame(t, 1.0)  # t seconds = frame t at 1 frame/s
        need = newest * framing.hop + framing.length  # samples that complete audio frame `newest`
        if newest < history - 1 or need > sequence.audio.num_samples:
            yield None
            continue
        if need > fed:
            stream.push(torch.from_numpy(sequence.audio.read(fed, need)))
            fed = need
        yield newest


def audio_track(sequence: Sequence, cam: str, stream: GCCStream, history: int,
                 locate: Callable[[int], tuple[Any, Any, str]], speaker: str) -> Track:
    """One audio-only estimate per video frame: `locate(newest audio frame)` -> (uv, xyz, state) once
    `history` audio frames exist; before (or past the recording) NaN, state "no-audio"."""
    times = sequence.frame_times(cam)
    uv, xyz, states = np.full((len(times), 2), np.nan), np.full((len(times), 3), np.nan), []
    for i, newest in enumerate(newest_audio_frames(sequence, cam, stream, history)):
        if newest is None:
            states.append("no-audio")
            continue
        uv[i], xyz[i], state = locate(newest)
        states.append(state)
    return Track(speaker, np.arange(len(times)), times, uv, xyz, state=states)
