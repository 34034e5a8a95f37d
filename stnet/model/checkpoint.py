"""Checkpoints: the weights as safetensors, the preset and configuration as JSON in the same file.

One ``.safetensors`` file holds every tensor of the model's state dict (parameters and BatchNorm
statistics) and, in its header metadata under the key ``"stnet"``, a JSON object::

    {"format": "stnet-checkpoint", "version": 1, "model": "STNet" | "GCFNet", "preset": "lite",
     "config": {... STNetConfig.to_dict() ...}, "sha256": "<digest of the tensors>", "metadata": {...}}

``metadata["thresholds"]`` = {"theta1": .., "theta2": .., ...}, where present, are the weights' calibrated
template thresholds (`stnet.calibration`); `load_checkpoint` puts them on ``model.thresholds``.

Reading never unpickles anything. A file that is not a safetensors file, lacks the JSON, fails its
checksum, or does not fit the model raises `CheckpointError` naming the file and the mismatch.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import save_file
from torch import Tensor

from avgeom import __version__

from ..atomic import atomic_path
from ..strict_json import to_json
from .audio import GCFNet
from .config import STNetConfig, Thresholds
from .stnet import STNet

FORMAT = "stnet-checkpoint"
VERSION = 1
_MODELS: dict[str, type[STNet] | type[GCFNet]] = {"STNet": STNet, "GCFNet": GCFNet}
_KINDS = {"STNet": "the whole tracker, from the stnet stage of `stnet train`",
          "GCFNet": "the audio branch alone, pre-trained by the gcfnet stage of `stnet train`"}


class CheckpointError(ValueError):
    """A checkpoint file that cannot be read or does not fit the model; the message names the file."""


def save_checkpoint(model: STNet | GCFNet, path: str | os.PathLike[str], *,
                    metadata: Mapping[str, Any] | None = None) -> Path:
    """Write ``model``'s weights, preset and configuration to ``path`` (atomically: a complete file or
    none). ``metadata``: any JSON-serialisable facts to keep with them (epoch, command, validation
    figures). Returns the path."""
    path = Path(path)
    tensors = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    header = {
        "format": FORMAT,
        "version": VERSION,
        "model": type(model).__name__,
        "preset": model.config.name,
        "config": model.config.to_dict(),
        "sha256": _digest(tensors),
        "package_version": __version__,  # the stnet-av version that wrote the file
        "metadata": dict(metadata or {}),
    }
    with atomic_path(path) as tmp:
        save_file(tensors, tmp, metadata={"stnet": to_json(header)})
    return path


def read_checkpoint(path: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, Tensor]]:
    """The JSON header and the tensors of a checkpoint, checked (format, version, checksum)."""
    path = Path(path)
    try:
        with safe_open(path, framework="pt") as f:
            meta = f.metadata() or {}
            tensors = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118 (safe_open has no iterator)
    except SafetensorError as e:
        raise CheckpointError(f"{path}: not a readable safetensors file ({e})") from None
    try:
        header = json.loads(meta["stnet"])
    except (KeyError, json.JSONDecodeError) as e:
        raise CheckpointError(f"{path}: no valid 'stnet' JSON header in the metadata ({e!r})") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not an {FORMAT} file")
    if header.get("version") != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {header.get('version')!r}, this code reads {VERSION}")
    fields = {"model": str, "preset": str, "config": dict, "sha256": str, "metadata": dict}
    bad = [k for k, kind in fields.items() if not isinstance(header.get(k), kind)]
    if bad:
        raise CheckpointError(f"{path}: header fields {bad} missing or of the wrong type")
    if header.get("sha256") != _digest(tensors):
        raise CheckpointError(f"{path}: the tensors do not match their checksum (the file is corrupted)")
    return header, tensors


def load_checkpoint(path: str | os.PathLike[str], *, preset: str | None = None,
                    overrides: Mapping[str, Any] | None = None,
                    model: type[STNet] | type[GCFNet] | None = None) -> STNet | GCFNet:
    """The model stored in ``path``, built from its own configuration, in eval mode, on the CPU.

    model: the kind the caller expects (`STNet` or `GCFNet`); a checkpoint of the other kind raises
    `CheckpointError` saying which kind it holds. preset: the preset the caller expects; a checkpoint of
    another preset raises `CheckpointError`.
    overrides: configuration fields to change that keep the weights' shapes (for example
    ``{"search_sizes": (300, 402, 550), "audio_size": 402}`` to track a ``reference`` model at the
    authors' test sizes); a change that alters a shape raises `CheckpointError` naming the tensors.
    """
    header, tensors = read_checkpoint(path)
    if preset is not None and header["preset"] != preset:
        raise CheckpointError(f"{path}: holds preset {header['preset']!r}, expected {preset!r}")
    model_type = _MODELS.get(header["model"])
    if model_type is None:
        raise CheckpointError(f"{path}: unknown model type {header['model']!r}, expected one of {list(_MODELS)}")
    if model is not None and model_type is not model:
        raise CheckpointError(f"{path}: holds a {header['model']} ({_KINDS[header['model']]}), expected an "
                              f"{model.__name__} ({_KINDS[model.__name__]})")
    config = _stored_config(header, path, overrides)
    if config.name != header["preset"]:
        raise CheckpointError(f"{path}: the header's preset {header['preset']!r} and its configuration's name "
                              f"{config.name!r} differ")
    try:
        built = model_type(config)
    except ValueError as e:  # a configuration the network cannot be built with (e.g. a template under its field)
        raise CheckpointError(f"{path}: bad configuration ({e})") from None
    _load_state(built, tensors, path)
    if isinstance(built, STNet):
        built.thresholds = _stored_thresholds(header, path)
    return built.eval()


def _stored_thresholds(header: dict, path: str | os.PathLike[str]) -> Thresholds | None:
    """The calibrated (theta1, theta2) of a checkpoint's metadata, checked, or None when it has none."""
    stored = header["metadata"].get("thresholds")
    if stored is None:
        return None
    try:
        t1, t2 = (float(stored[k]) for k in ("theta1", "theta2"))
    except (TypeError, KeyError, ValueError) as e:
        raise CheckpointError(f"{path}: metadata.thresholds: expected theta1 and theta2 numbers ({e!r})") from None
    if not 0 < t2 < t1:
        raise CheckpointError(f"{path}: metadata.thresholds: expected 0 < theta2 < theta1, got {t1}, {t2}")
    return Thresholds(t1, t2)


SHIPPED_WEIGHTS = Path(__file__).parent.parent / "weights" / "stnet-lite.safetensors"
"""The stnet-lite weights shipped with the package (``stnet/weights/README.md`` says how they were made)."""


def load_model(weights: str | os.PathLike[str] | None = None) -> STNet:
    """The STNet of the checkpoint `weights`, or of the shipped weights when None (see `load_checkpoint`)."""
    path = Path(weights) if weights is not None else SHIPPED_WEIGHTS
    if not path.is_file():
        raise FileNotFoundError(f"weights: {path} does not exist" + (
            "; this install ships no trained weights yet: train some with `stnet train` and pass --weights"
            if weights is None else ""))
    return load_checkpoint(path, model=STNet)  # type: ignore[return-value]


def _stored_config(header: dict, path: str | os.PathLike[str], overrides: dict | None = None) -> STNetConfig:
    """The configuration stored in a checkpoint's header, with `overrides` applied."""
    try:
        return STNetConfig.from_dict(header["config"]).replace(**dict(overrides or {}))
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{path}: bad configuration ({e})") from None


def load_weights(model: STNet | GCFNet, path: str | os.PathLike[str]) -> None:
    """Load ``path`` into an existing model of the same type and configuration (to resume training)."""
    header, tensors = read_checkpoint(path)
    if header["model"] != type(model).__name__:
        raise CheckpointError(f"{path}: holds a {header['model']}, the model is a {type(model).__name__}")
    mine = model.config.to_dict()
    theirs = _stored_config(header, path).to_dict()  # fills in fields added since the file was written
    if header["preset"] != model.config.name or theirs != mine:
        fields = sorted(k for k in mine.keys() | theirs.keys() if mine.get(k) != theirs.get(k))
        diff = "; ".join(f"{k}: {theirs.get(k)!r} in the file, {mine.get(k)!r} in the model" for k in fields)
        raise CheckpointError(
            f"{path}: holds preset {header['preset']!r}, the model is preset {model.config.name!r}"
            + (f"; configurations differ in {diff}" if diff else "")
        )
    _load_state(model, tensors, path)


def _load_state(model: torch.nn.Module, tensors: dict[str, Tensor], path: Path | str | os.PathLike[str]) -> None:
    expected = model.state_dict()
    missing = sorted(expected.keys() - tensors.keys())
    unexpected = sorted(tensors.keys() - expected.keys())
    shapes = sorted(
        f"{k} {tuple(tensors[k].shape)} in the file, {tuple(v.shape)} in the model"
        for k, v in expected.items()
        if k in tensors and tensors[k].shape != v.shape
    )
    if missing or unexpected or shapes:
        parts = [f"{label}: {', '.join(items[:5])}{' ...' if len(items) > 5 else ''}"
                 for label, items in (("missing", missing), ("unexpected", unexpected), ("shapes differ", shapes))
                 if items]
        raise CheckpointError(f"{path}: does not fit the model ({'; '.join(parts)})")
    model.load_state_dict(tensors)


def _digest(tensors: Mapping[str, Tensor]) -> str:
    """SHA-256 over the names, dtypes, shapes and bytes of the tensors, in name order."""
    h = hashlib.sha256()
    for name in sorted(tensors):
        t = tensors[name]
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.detach().cpu().contiguous().reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()
