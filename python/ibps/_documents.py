"""Python documents (dicts, lists, numpy arrays) as JSON text for the native parser."""

from __future__ import annotations

import json
import math
from typing import Any

from .errors import InvalidInputError


def _plain(value: Any, place: str) -> Any:
    """``value`` with numpy arrays and scalars turned into lists and Python numbers; NaN and
    infinities (which JSON cannot hold) raise InvalidInputError naming their place."""
    if isinstance(value, dict):
        return {k: _plain(v, f"{place}.{k}" if place else str(k)) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{place}[{i}]") for i, v in enumerate(value)]
    tolist = getattr(value, "tolist", None)
    if tolist is not None and not isinstance(value, (str, bytes)):
        # numpy arrays and numpy scalars
        return _plain(tolist(), place)
    if isinstance(value, float) and not math.isfinite(value):
        raise InvalidInputError(
            f"{place or '(top level)'}: {value} is not finite (a model holds finite numbers only)"
        )
    return value


def to_json(document: Any) -> str:
    """The JSON text of an ``ibps-mdp/1`` document given as Python objects."""
    return json.dumps(_plain(document, ""), allow_nan=False)
