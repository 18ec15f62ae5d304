"""Replace a generated block of RESULTS.md: the shared step of the ``results_*_tables.py`` scripts.

A block is everything between a ``<!-- NAME tables: begin -->`` and its ``end`` marker; the prose
around it is hand-written and left as it is.
"""

from __future__ import annotations

import re
from pathlib import Path


def write_block(results: Path, begin: str, end: str, text: str) -> None:
    """Put ``text`` (which starts with ``begin`` and ends with ``end``) in place of that block."""
    old = results.read_text()
    pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end), re.S)
    if not pattern.search(old):
        raise SystemExit(f"{results}: no '{begin}' ... '{end}' block to replace")
    results.write_text(pattern.sub(lambda _: text, old))
    print(f"wrote the tables into {results}")
