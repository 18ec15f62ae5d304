"""``retinakit report``: RESULTS.md's tables (and README.md's summary) from the shipped files.

One module per experiment file in ``experiments/`` (:mod:`table5`, :mod:`fig8`,
:mod:`paper_camera`, :mod:`any_object` with :mod:`centre_probe`, :mod:`tracking`), plus
:mod:`summary` (the table that opens RESULTS.md and stands in README.md), :mod:`bench` (the
``make bench-record`` records) and :mod:`algos` (issue #57's TD3/SAC/DDPG comparison, shown once
results/algos/ holds runs); :mod:`blocks` holds what they share. Each reads the artifacts its
experiment made (evaluations in results/, the zoo's models in model_cards/) and prints its
blocks; nothing is typed in. ``mode="write"`` puts them into the files (and draws their
figures), ``mode="check"`` fails when a committed file is not byte for byte what the shipped
files give (tests/test_results_tables.py).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field

from retinakit.errors import ConfigError

#: The report's modules, in the order their blocks are written.
MODULES = ("summary", "table5", "fig8", "paper_camera", "any_object", "tracking", "algos",
           "bench")
MODES = ("print", "write", "check")


@dataclass
class ReportConfig:
    """What ``retinakit report`` does.

    ``mode``: ``print`` the blocks, ``write`` them into RESULTS.md / README.md (and draw their
    figures into docs/results/), or ``check`` that the committed files already say exactly that.
    ``sections``: the report modules to do (:data:`MODULES`; empty: all)."""

    mode: str = "check"
    sections: list[str] = field(default_factory=list)


@dataclass
class ReportResult:
    """What :func:`report` did: the blocks it looked at, and, under ``check``, the unified
    diff of each that differs from its file (empty: all up to date)."""

    blocks: list[str]
    changed: list[str]
    diffs: list[str]


def report_blocks(sections: list[str] | None = None) -> list:
    """The :class:`~retinakit.report.blocks.Block` s of ``sections`` (default: every module)."""
    names = list(sections or MODULES)
    unknown = [n for n in names if n not in MODULES]
    if unknown:
        raise ConfigError(f"report: no section {unknown[0]!r} (sections: {', '.join(MODULES)})")
    found = []
    for name in names:
        found.extend(importlib.import_module(f"retinakit.report.{name}").BLOCKS)
    return found


def report(config: ReportConfig) -> ReportResult:
    """Print, write or check the report's blocks (see :class:`ReportConfig`)."""
    from retinakit.report.blocks import ROOT, block_diff, replace_block

    if config.mode not in MODES:
        raise ConfigError(f"report: mode {config.mode!r} is not one of {', '.join(MODES)}")
    done, changed, diffs = [], [], []
    for block in report_blocks(config.sections):
        path = ROOT / block.target
        text = block.text()
        done.append(f"{block.target}: {block.name}")
        if config.mode == "print":
            print(text)
        elif config.mode == "check":
            diff = block_diff(path, block.begin, block.end, text)
            if diff:
                diffs.append(diff)
                changed.append(f"{block.target}: {block.name}")
        else:
            if replace_block(path, block.begin, block.end, text):
                changed.append(f"{block.target}: {block.name}")
            if block.figure is not None:
                block.figure()
    return ReportResult(blocks=done, changed=changed, diffs=diffs)
