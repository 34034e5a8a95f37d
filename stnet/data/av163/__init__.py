"""The AV16.3 layout: read a user's copy of the corpus, and write synthetic scenes the same way.

Files of sequence ``<seq>`` (anywhere under its folder; base names must be unique), with c the camera
number (``cam<c>``), p the person number (``person<p>``), k = 1..8 the microphone of array a = 1, 2:

- `<seq>_array<a>_mic<k>.wav`: mono 16-bit PCM, channel 8 (a - 1) + k - 1 of the rig's microphones.
- `<seq>_cam<c>_jpg/img/*.jpg`: video frames, one image per frame in natural sort order (the writer names
  them 000001.jpg, 000002.jpg, ...); or `<seq>_cam<c>_divx_audio.avi`, the video as one file (read with
  OpenCV; the writer makes Motion-JPEG).
- `<seq>_timings_cam<c>`: one line `hh:mm:ss.ff s.ff n` per video frame. hh:mm:ss.ff is the frame's
  timecode with ff in **video frames** (25 Hz), not hundredths. Only the timecode is read; the writer puts
  the timecode's seconds with ff as two decimals in field 2 and the 1-based frame number in field 3.
- `<seq>-cam<c>-person<p>-interpolated-reprojected.mouthgt`: 2D mouth, `frame t flag x y` per annotated
  frame: frame 1-based, flag 1 when the mouth is in the field of view, x y 1-based pixels. Column 2 is
  not read (the writer puts the timecode in seconds).
- `<seq>-person<p>-interpolated.3dmouthgt`: 3D mouth, `t n x y z` per row: t seconds on the timecode
  clock, x y z world metres. Column 2 is not read (the writer puts n = 25 t).
- `<seq>_cam<c>-person<p>_GT2D.txt`: face box per frame (row k = frame k): `x y w h`, top-left corner
  1-based, `nan` when unknown. STNet's file, not the corpus's; `<seq>_cam<c>_GT2D.txt` is person 1's.
- `<seq>_cam<c>-person<p>_flags.csv` (**this project's addition**; the corpus has no such file): header
  `frame,visible,speaking`, one row per frame (1-based); visible 0/1 (in the image and not occluded),
  speaking 1/0/nan (nan: unknown).
- `<seq>_stnet.json` (**this project's addition**, written by `write_av163_sequence`): the rig
  (``"av16.3"``, or ``"calib"`` for a copy of the calibration folder's files in `<seq>/calib/`) and the
  audio start on the timecode clock.

Clock (the AV3T recipe): the audio starts at timecode 10 s, so a frame with timecode T is at T - 10 s on the
sequence's audio clock and the reference's audio lag of a camera is its first timecode - 10 s. Frame
times are read as exactly ``(n - 250) / 25`` for a timecode of n frames; 3D ground truth rows join the
frames of each camera by timecode (nearest 25 Hz frame). Pixels are 1-based on disk and 0-based in
memory: x, y are shifted by one in decimal arithmetic, so writing then reading gives the same float64.

Round trip: `read_av163_sequence(write_av163_sequence(...))` returns the same frame times (when they are
``(n - 250) / 25``, e.g. ``np.arange(first, first + F) / 25``), the same ground truth bit for bit, audio
quantised to 16 bits (``rint(32768 x) / 32768``) and JPEG-compressed frames. The 3D mouth is stored once
per person, so cameras' frames at the same instant share it. Same input, same bytes.
"""

from .lines import (
    AUDIO_START_S,
    format_timecode,
    parse_timecode,
    read_boxes,
    read_flags,
    read_mouth2d,
    read_mouth3d,
    read_timings,
)
from .names import Av163Files
from .reader import read_av163_sequence
from .writer import write_av163_sequence

__all__ = [
    "AUDIO_START_S",
    "Av163Files",
    "format_timecode",
    "parse_timecode",
    "read_av163_sequence",
    "read_boxes",
    "read_flags",
    "read_mouth2d",
    "read_mouth3d",
    "read_timings",
    "write_av163_sequence",
]
