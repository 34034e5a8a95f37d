"""The README's acoustics example runs as written and reaches the error it states."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_acoustics_example_localises_to_the_stated_error():
    text = README.read_text()
    code = re.search(r"<!-- acoustics-example -->\n```python\n(.*?)```", text, re.S).group(1)
    out = io.StringIO()
    namespace: dict = {}
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(README), "exec"), namespace)
    printed = out.getvalue().strip()
    stated = re.search(r"it prints `(error [0-9.]+ cm)`", text).group(1)
    assert printed == stated
    error = float(printed.split()[1]) / 100
    assert error < 0.01  # the example localises to under a centimetre
