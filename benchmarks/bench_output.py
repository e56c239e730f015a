"""The output block the benchmarks end with: their result as one JSON object or one line a key.

    from bench_output import print_result
    print_result(result, as_json=args.json)

This module imports no other module of benchmarks/.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

__all__ = ["print_result"]


def print_result(result: Mapping[str, Any], as_json: bool, indent: int | None = None) -> None:
    """Print ``result``: ``json.dumps(result, indent=indent)`` if ``as_json``, else one
    ``key: value`` line a key, the keys right-aligned to the longest."""
    if as_json:
        print(json.dumps(result, indent=indent))
        return
    width = max((len(str(k)) for k in result), default=0)
    for key, value in result.items():
        print(f"{key!s:>{width}}: {value}")
