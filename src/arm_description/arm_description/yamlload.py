"""One YAML reader for every armlab file: ``yaml.safe_load`` with libyaml's C parser when it has it.

The C parser (``yaml.CSafeLoader``) builds the same objects with the same safe constructor and
resolver as ``yaml.SafeLoader``, about nine times faster (idle, 2026-12-17: the arm file 14 ms ->
1.6 ms, ``physics_models.yaml`` 18 ms -> 2.3 ms per parse; several such files at every node start).
Text the C parser refuses is parsed again with the pure-Python parser, so that a ``yaml.YAMLError``
carries the messages (and line/column marks) the docs and the error tests show, whichever parser
PyYAML was built with.
"""

from __future__ import annotations

from typing import Any

import yaml

_FAST = yaml.CSafeLoader if getattr(yaml, "__with_libyaml__", False) else None


def safe_yaml(text: str) -> Any:
    """Parse ``text`` as ``yaml.safe_load`` would; a ``yaml.YAMLError`` has the pure parser's message."""
    if _FAST is not None:
        try:
            return yaml.load(text, Loader=_FAST)
        except yaml.YAMLError:
            pass  # the same text again below, for the familiar message
    return yaml.safe_load(text)
