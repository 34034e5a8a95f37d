"""stnet: the STNet audio-visual speaker tracker, its data, training, evaluation and command line."""

from importlib.util import find_spec as _find_spec

_EXTRAS = ("cv2", "matplotlib", "pyroomacoustics", "safetensors", "soundfile", "tqdm")
_MISSING = [m for m in _EXTRAS if not _find_spec(m)]
if _MISSING:
    raise ImportError(f"stnet needs its extra dependencies (missing: {', '.join(_MISSING)}): "
                      "pip install 'stnet-av[stnet]' (in the repository: pip install '.[stnet]')")
