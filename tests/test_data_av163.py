"""The AV16.3 layout: timecodes, ground truth files, the reader on corpus-format fixtures, the writer."""

from __future__ import annotations

import csv
import shutil
from decimal import Decimal, localcontext
from pathlib import Path

import cv2
import numpy as np
import pytest
import soundfile as sf
from hypothesis import given
from hypothesis import strategies as st

import avgeom
from stnet.data import DataFormatError, GroundTruth, MissingFilesError, read_av163_sequence, write_av163_sequence
from stnet.data.av163 import Av163Files, format_timecode, parse_timecode, read_timings, tables
from stnet.data.files import format_shifted, parse_shifted
from stnet.data.media import ArrayAudio

FS = 16000
NAME = "seq24-2p-0111"
LAGS = {"cam1": 21, "cam2": -7, "cam3": 40}  # frames; the reference's seq24 lags
F = 6


def _image(k: int, c: int) -> np.ndarray:
    """A smooth RGB test image (JPEG keeps it within a few levels)."""
    u, v = np.meshgrid(np.arange(360), np.arange(288))
    return np.stack([(u // 2 + 20 * k) % 256, (v // 2 + 40 * c) % 256, np.full_like(u, 128)], -1).astype(np.uint8)


def _frames(c: int, count: int = F):
    """Camera c's test images, made on demand (the writer consumes iterables once)."""
    return (_image(k, c) for k in range(count))


def _truth(rig, cam: str, person: int, times: np.ndarray) -> GroundTruth:
    t = times[:, None]
    mouth3d = np.hstack([0.3 * np.cos(t + person), 0.5 * np.sin(t) - 0.4 * person, 0.4 + 0.1 * t])
    uv = np.asarray(rig.cameras[cam].project(mouth3d))
    mouth3d[1] = uv[1] = np.nan  # one unknown frame
    box = np.hstack([uv - [12.25, 20.5], np.full((len(t), 2), [24.5, 30.0])])
    speaking = np.array([1.0, 0.0, np.nan, 1.0, 1.0, 0.0])[: len(t)]
    return GroundTruth(mouth3d, uv, box, np.isfinite(uv).all(-1), speaking)


@pytest.fixture(scope="module")
def scene(rig):
    times = {cam: (np.arange(F) + lag) / 25 for cam, lag in LAGS.items()}
    rng = np.random.default_rng(1)
    audio = (rng.integers(-20000, 20000, size=(16, FS)) / 32768).astype(np.float32)
    truth = {cam: {f"person{p}": _truth(rig, cam, p, t) for p in (1, 2)} for cam, t in times.items()}
    return times, audio, truth


def _write(folder: Path, scene, video: str = "jpg", name: str = NAME, **kw) -> Path:
    times, audio, truth = scene
    frames = {cam: _frames(int(cam[-1])) for cam in times}
    return write_av163_sequence(folder, name, "av16.3", frames, times, audio, FS, truth, video, **kw)


@pytest.fixture(scope="module")
def written(tmp_path_factory, scene) -> Path:
    return _write(tmp_path_factory.mktemp("av163"), scene)


def _same_truth(a: GroundTruth, b: GroundTruth) -> None:
    for field in ("mouth3d", "mouth2d", "face_box", "visible", "speaking"):
        x, y = getattr(a, field), getattr(b, field)
        assert x.dtype.kind == y.dtype.kind and np.array_equal(x, y, equal_nan=True), field


# --- timecodes ---------------------------------------------------------------------------------------------

def test_timecode_ff_counts_frames_not_hundredths():
    assert parse_timecode("00:00:10.21") == 10 * 25 + 21
    assert parse_timecode("01:02:03.24") == ((1 * 60 + 2) * 60 + 3) * 25 + 24
    assert parse_timecode("00:00:10.50", fps=100) == 1050
    for bad in ("00:00:10.25", "00:60:00.00", "10.21", "00:00:10,21", "0:0:1.2"):
        with pytest.raises(ValueError, match="timecode"):
            parse_timecode(bad)


@given(st.integers(0, 99 * 3600 * 25))
def test_timecode_round_trip(frames):
    assert parse_timecode(format_timecode(frames)) == frames


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_one_based_shift_is_exact_for_every_float(x):
    text = format_shifted(x, 1)
    assert parse_shifted(text, -1) == x  # bit for bit
    with localcontext() as exact:
        exact.prec = 800
        assert Decimal(text) == Decimal(repr(x)) + 1  # on disk: the shortest decimal of x, plus one exactly


def test_timing_file_errors_name_file_and_line(tmp_path):
    path = tmp_path / "x_timings_cam1"
    path.write_text("00:00:10.00 10.00 1\n00:00:10.3x 10.30 2\n")
    with pytest.raises(DataFormatError, match=r"x_timings_cam1, line 2: timecode"):
        read_timings(path)
    path.write_text("00:00:10.00 10.00 1\n00:00:10.01\n")
    with pytest.raises(DataFormatError, match=r"line 2: expected at least 3 fields"):
        read_timings(path)
    path.write_text("00:00:10.02 10.02 1\n00:00:10.01 10.01 2\n")
    with pytest.raises(DataFormatError, match="goes back in time"):
        read_timings(path)
    path.write_text("00:00:10.02 ten 1\n")
    with pytest.raises(DataFormatError, match="field 2: expected a number"):
        read_timings(path)


# --- writer -> reader ----------------------------------------------------------------------------------------

def test_round_trip_is_exact(written, scene):
    times, audio, truth = scene
    seq = read_av163_sequence(written)
    assert seq.name == NAME and seq.cameras == ["cam1", "cam2", "cam3"] and seq.rig.name == "av16.3"
    for cam in times:
        assert np.array_equal(seq.frame_times(cam), times[cam])
        assert seq.offset(cam) == LAGS[cam] / 25
        got = seq.truth(cam)
        assert sorted(got) == ["person1", "person2"]
        for person, gt in truth[cam].items():
            _same_truth(got[person], gt)
    assert (seq.audio.fs, seq.audio.num_channels, seq.audio.num_samples) == (FS, 16, FS)
    assert np.array_equal(seq.audio.read(0, FS), audio)  # multiples of 1/32768 survive 16-bit PCM exactly


def test_written_files_are_the_corpus_names(written):
    files = Av163Files(NAME)
    names = {p.name for p in written.iterdir()}
    expected = {files.wav(ch) for ch in range(16)} | {files.info()} | {files.mouth3d(p) for p in (1, 2)}
    for c in (1, 2, 3):
        expected |= {files.timings(c), files.jpg_folder(c)}
        expected |= {f(c, p) for p in (1, 2) for f in (files.mouth2d, files.boxes, files.flags)}
    assert names == expected
    assert files.wav(0) == f"{NAME}_array1_mic1.wav" and files.wav(15) == f"{NAME}_array2_mic8.wav"
    assert sorted(p.name for p in (written / files.jpg_folder(1) / "img").iterdir())[0] == "000001.jpg"
    first = (written / files.timings(1)).read_text().splitlines()[0]
    assert first == "00:00:10.21 10.21 1"  # lag 21 frames = 0.84 s: timecode 10 s + 21 frames


def test_pixels_are_one_based_on_disk(written, scene):
    _, _, truth = scene
    files = Av163Files(NAME)
    row = (written / files.mouth2d(1, 1)).read_text().splitlines()[0].split()
    uv = truth["cam1"]["person1"].mouth2d[0]
    assert row[0] == "1" and row[2] == "1"
    assert float(row[3]) == pytest.approx(uv[0] + 1, abs=1e-12) and float(row[4]) == pytest.approx(uv[1] + 1, abs=1e-12)
    box = (written / files.boxes(1, 1)).read_text().splitlines()[0].split()
    assert float(box[0]) == pytest.approx(uv[0] - 12.25 + 1, abs=1e-12) and box[2:] == ["24.5", "30.0"]
    assert (written / files.boxes(1, 1)).read_text().splitlines()[1] == "nan nan 24.5 30.0"  # mouth unknown


def test_hand_written_corpus_files_convert_to_zero_based(tmp_path, written):
    seq_dir = tmp_path / NAME
    shutil.copytree(written, seq_dir)
    files = Av163Files(NAME)
    (seq_dir / files.mouth2d(1, 1)).write_text("2 10.88 1 100.5 50.25\n4 10.96 0 -3.1 7\n")
    (seq_dir / files.boxes(1, 1)).write_text("11,21,30,40\n1 1 5 5\n")
    gt = read_av163_sequence(seq_dir).truth("cam1")["person1"]
    assert np.array_equal(gt.mouth2d[1], [99.5, 49.25]) and np.array_equal(gt.mouth2d[3], [-4.1, 6.0])
    assert np.isnan(gt.mouth2d[[0, 2, 4, 5]]).all()
    assert np.array_equal(gt.face_box[:2], [[10, 20, 30, 40], [0, 0, 5, 5]]) and np.isnan(gt.face_box[2:]).all()


def test_frames_by_index_and_time(written):
    seq = read_av163_sequence(written)
    for k in (3, 0, 5, 4):
        image = seq.frame("cam2", k)
        assert image.shape == (288, 360, 3) and image.dtype == np.uint8
        assert np.abs(image.astype(int) - _image(k, 2)).mean() < 2.0
    index, image = seq.frame_at("cam2", (-7 + 2) / 25 + 0.01)
    assert index == 2 and np.array_equal(image, seq.frame("cam2", 2))
    with pytest.raises(IndexError, match="before"):
        seq.frame_at("cam2", -1.0)
    with pytest.raises(IndexError, match="out of range"):
        seq.frame("cam2", F)
    with pytest.raises(KeyError, match="cam4"):
        seq.frame_times("cam4")


def test_avi_variant_reads_frames_in_any_order(tmp_path, scene):
    folder = _write(tmp_path, scene, video="avi")
    assert (folder / Av163Files(NAME).avi(1)).is_file() and not (folder / Av163Files(NAME).jpg_folder(1)).exists()
    with read_av163_sequence(folder) as seq:
        assert seq.num_frames("cam1") == F
        for k in (4, 1, 2, 5, 0):
            assert np.abs(seq.frame("cam1", k).astype(int) - _image(k, 1)).mean() < 3.0
        with pytest.raises(MissingFilesError, match="jpg"):
            read_av163_sequence(folder, video="jpg")


def test_same_input_same_bytes(tmp_path, scene):
    for video in ("jpg", "avi"):
        a, b = (_write(tmp_path / f"{video}{i}", scene, video) for i in (1, 2))
        files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
        assert files_a == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
        for rel in files_a:
            assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


def test_reader_is_lazy(written, monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("read too early")

    monkeypatch.setattr(cv2, "imread", refuse)
    monkeypatch.setattr(cv2, "imdecode", refuse)
    monkeypatch.setattr(sf, "read", refuse)
    seq = read_av163_sequence(written)
    seq.truth("cam1")
    with pytest.raises(AssertionError, match="too early"):
        seq.frame("cam1", 0)
    with pytest.raises(AssertionError, match="too early"):
        seq.audio.read(0, 10)


def test_audio_windows_outside_the_recording_are_zeros(written, scene):
    _, audio, _ = scene
    a = read_av163_sequence(written).audio
    assert not a.read(-100, 0).any() and a.read(-100, 0).shape == (16, 100)
    assert not a.read(FS, FS + 50).any() and a.read(5, 5).shape == (16, 0)
    w = a.read(-10, 20)
    assert w.dtype == np.float32 and not w[:, :10].any() and np.array_equal(w[:, 10:], audio[:, :20])
    w = a.read(FS - 5, FS + 5)
    assert np.array_equal(w[:, :5], audio[:, -5:]) and not w[:, 5:].any()
    with pytest.raises(ValueError, match="start <= stop"):
        a.read(10, 5)
    memory = ArrayAudio(audio, FS)  # the in-memory source follows the same window rules
    for start, stop in ((-10, 20), (FS - 5, FS + 5), (-3, FS + 3), (7, 7), (FS + 1, FS + 9)):
        assert np.array_equal(memory.read(start, stop), a.read(start, stop))


def test_calibration_folder_travels_with_the_sequence(tmp_path, scene):
    times, audio, truth = scene
    rig_dir = tmp_path / "myrig"
    shutil.copytree(avgeom.calibration_folder("av16.3"), rig_dir)
    frames = {cam: _frames(1) for cam in times}
    out = write_av163_sequence(tmp_path, NAME, rig_dir, frames, times, audio, FS, truth)
    assert (out / "calib" / "camera1.Pmat.cal").read_bytes() == (rig_dir / "camera1.Pmat.cal").read_bytes()
    seq = read_av163_sequence(out)
    assert seq.rig.name == "calib" and sorted(seq.rig.cameras) == ["cam1", "cam2", "cam3"]


# --- corpus folders (no project files) ------------------------------------------------------------------------

@pytest.fixture
def corpus_copy(tmp_path, written) -> Path:
    """The written sequence stripped of this project's additions, one person, STNet's single GT2D file."""
    seq_dir = tmp_path / NAME
    shutil.copytree(written, seq_dir)
    for pattern in ("*_stnet.json", "*_flags.csv", "*person2*"):
        for p in seq_dir.glob(pattern):
            p.unlink()
    for c in (1, 2, 3):
        (seq_dir / f"{NAME}_cam{c}-person1_GT2D.txt").rename(seq_dir / f"{NAME}_cam{c}_GT2D.txt")
    return seq_dir


def test_corpus_folder_without_project_files(corpus_copy, scene):
    _, _, truth = scene
    path = corpus_copy / Av163Files(NAME).mouth3d(1)
    lines = path.read_text().splitlines()
    lines[0] = lines[0].split()[0] + " 0 15.02 4.85 -0.29"  # a garbage row like seq25's
    path.write_text("\n".join(lines) + "\n")
    seq = read_av163_sequence(corpus_copy)
    gt, expected = seq.truth("cam2")["person1"], truth["cam2"]["person1"]
    assert list(seq.truth("cam2")) == ["person1"]
    assert np.array_equal(gt.face_box, expected.face_box, equal_nan=True)  # from <seq>_cam1_GT2D.txt
    assert np.array_equal(gt.visible, np.isfinite(expected.mouth2d).all(-1))  # the in-view flag
    assert np.isnan(gt.speaking).all()  # unknown without the flags file
    assert np.isnan(gt.mouth3d[0]).all()  # cam2's first frame: the garbage row, outside the room, dropped
    assert np.array_equal(gt.mouth3d[2:], expected.mouth3d[2:])
    kept = read_av163_sequence(corpus_copy, drop_outside_room=False).truth("cam2")["person1"]
    assert np.array_equal(kept.mouth3d[0], [15.02, 4.85, -0.29])


def test_missing_files_are_all_listed(corpus_copy):
    files = Av163Files(NAME)
    (corpus_copy / files.wav(3)).unlink()
    (corpus_copy / files.wav(12)).unlink()
    shutil.rmtree(corpus_copy / files.jpg_folder(2))
    with pytest.raises(MissingFilesError) as err:
        read_av163_sequence(corpus_copy)
    assert err.value.missing == [files.wav(3), files.wav(12), f"{files.jpg_folder(2)}/img/*.jpg or {files.avi(2)}"]


def test_mismatched_audio_and_video_are_named(corpus_copy):
    files = Av163Files(NAME)
    wav = corpus_copy / files.wav(5)
    sf.write(wav, np.zeros(FS - 1, dtype=np.int16), FS, subtype="PCM_16")
    with pytest.raises(DataFormatError, match=rf"{files.wav(5)}: {FS - 1} samples, expected {FS}"):
        read_av163_sequence(corpus_copy)
    sf.write(wav, np.zeros(FS, dtype=np.int16), 8000, subtype="PCM_16")
    with pytest.raises(DataFormatError, match=rf"{files.wav(5)}: sample rate 8000 Hz, expected {FS} Hz"):
        read_av163_sequence(corpus_copy)
    wav.write_bytes(b"not a wav")
    with pytest.raises(DataFormatError, match=rf"{files.wav(5)}: not a readable sound file"):
        read_av163_sequence(corpus_copy)
    sf.write(wav, np.zeros(FS, dtype=np.int16), FS, subtype="PCM_16")
    (corpus_copy / files.jpg_folder(3) / "img" / "000006.jpg").unlink()
    seq = read_av163_sequence(corpus_copy)  # frames go by their number: 000006.jpg is frame 5, missing
    with pytest.raises(DataFormatError, match="frame 5: its image file is missing"):
        seq.frame("cam3", 5)


def test_malformed_ground_truth_is_named(corpus_copy):
    files = Av163Files(NAME)
    path = corpus_copy / files.mouth2d(2, 1)
    path.write_text("1 0 1 10 10\n9 0 1 10 10\n")
    with pytest.raises(DataFormatError, match=r"mouthgt, line 2: frame 9 outside the video's frames 1..6"):
        read_av163_sequence(corpus_copy).truth("cam2")
    path.write_text("1 0 1 10 ten\n")
    with pytest.raises(DataFormatError, match=r"mouthgt, line 1: y: expected a number, got 'ten'"):
        read_av163_sequence(corpus_copy).truth("cam2")
    (corpus_copy / files.boxes(2, None)).write_text("1 1 1 1\n" * (F + 1))
    path.write_text("")
    with pytest.raises(DataFormatError, match=r"GT2D.txt, line 7: more rows than the video's 6 frames"):
        read_av163_sequence(corpus_copy).truth("cam2")


# --- writer input checks -------------------------------------------------------------------------------------

def test_writer_rejects_bad_input_and_leaves_nothing(tmp_path, scene):
    times, audio, truth = scene

    def attempt(**change) -> str:
        args = {"frames": {cam: _frames(1) for cam in times}, "frame_times": times,
                "audio": audio, "truth": truth, **change}
        with pytest.raises(ValueError) as err:
            write_av163_sequence(tmp_path, NAME, "av16.3", args["frames"], args["frame_times"], args["audio"], FS,
                                 args["truth"])
        assert list(tmp_path.iterdir()) == []
        return str(err.value)

    assert "1/25 s frames" in attempt(frame_times={**times, "cam1": times["cam1"] + 0.01})
    assert "expected shape (16, samples)" in attempt(audio=audio[:8])
    assert "[-1, 1]" in attempt(audio=audio * 2)
    short = {cam: _frames(1, F - 1) for cam in times}
    assert "5 frames, but frame_times['cam1'] has 6" in attempt(frames=short)
    small = {cam: (np.zeros((10, 10, 3), np.uint8) for _ in range(F)) for cam in times}
    assert "expected RGB uint8 of shape (288, 360, 3)" in attempt(frames=small)
    assert "names like 'person1'" in attempt(truth={"cam1": {"alice": truth["cam1"]["person1"]}})
    assert "camera 'cam7'" in attempt(truth={"cam7": {}})
    same_time = {**times, "cam2": times["cam1"]}
    moved = {**truth, "cam2": {"person1": _shifted(truth["cam1"]["person1"])}}
    assert "differs from cam1's" in attempt(frame_times=same_time, truth=moved)


def _shifted(gt: GroundTruth) -> GroundTruth:
    return GroundTruth(gt.mouth3d + 0.01, gt.mouth2d, gt.face_box, gt.visible, gt.speaking)


def test_writer_refuses_to_overwrite_unless_asked(tmp_path, scene):
    _write(tmp_path, scene)
    with pytest.raises(FileExistsError, match="overwrite=True"):
        _write(tmp_path, scene)
    assert _write(tmp_path, scene, overwrite=True) == tmp_path / NAME
    assert [p.name for p in tmp_path.iterdir()] == [NAME]


# --- the paper's tables and the sync check ---------------------------------------------------------------------

def test_tables():
    # the reference code's lag of seq24 agrees with the one derived from the corpus timecodes
    assert tables.paper_lag("seq24-2p-0111", "cam2") == tables.TIMECODE_LAG_FRAMES["seq24"][1] / 25
    with pytest.raises(KeyError, match="no entry for seq25"):
        tables.paper_lag("seq25-2p-0111", "cam1")
    for key, (start, end) in tables.START_END.items():
        assert all(0 < s < e for s, e in zip(start, end)), key
        assert tables.start_end(key, "cam2") == (start[1] - 1, end[1] - 1)  # published 1-based, returned 0-based
    # a training sequence is tracked over one stretch of audio time on all three cameras, so frame + lag
    # is the same on each; seq02's is not, because its cam2 and cam3 lags are seq01's (docs/decisions.md, B18)
    for key in ("seq01", "seq03", "seq18"):
        for frames in tables.START_END[key]:
            assert len({f + lag for f, lag in zip(frames, tables.LAG_FRAMES[key])}) == 1, key
    assert len({f + lag for f, lag in zip(tables.START_END["seq02"][0], tables.LAG_FRAMES["seq02"])}) == 3


def test_sync_check_agrees_on_seq24_and_flags_seq02(written, tmp_path, scene):
    assert all(check.agrees for check in tables.check_sequence_lags(read_av163_sequence(written)))
    # a seq02 whose timing files follow the session's clock: cam1 as the table says, cams 2-3 moved 1 s
    times, audio, _ = scene
    lags = {"cam1": 197, "cam2": 177, "cam3": 206}
    moved = {cam: (np.arange(F) + lag) / 25 for cam, lag in lags.items()}
    frames = {cam: _frames(1) for cam in times}
    folder = write_av163_sequence(tmp_path, "seq02-1p-0000", "av16.3", frames, moved, audio, FS, {})
    checks = tables.check_sequence_lags(read_av163_sequence(folder))
    assert [c.agrees for c in checks] == [True, False, False]
    assert str(checks[1]) == "seq02 cam2: table +6.08 s, measured +7.08 s (+25 frames) DISAGREES"


def test_timecode_lags_of_the_real_ground_truth(av163_data):
    """The first frame's timecode (t_s of frame 1 in the 2D GT) - 10 s is the reference's lag."""
    for key, lags in tables.TIMECODE_LAG_FRAMES.items():
        for c, lag in enumerate(lags, start=1):
            with open(av163_data / "gt" / key / f"person1_cam{c}_mouth2d.csv") as f:
                rows = list(csv.DictReader(f))
            assert rows[0]["frame"] == "1"
            assert round((float(rows[0]["t_s"]) - 10.0) * 25) == lag, (key, c)
            assert tables.START_END[key][1][c - 1] <= len(rows), (key, c)  # the tracked range is annotated
            if key in tables.LAG_FRAMES:
                assert tables.LAG_FRAMES[key][c - 1] == lag
