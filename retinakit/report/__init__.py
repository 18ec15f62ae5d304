"""``retinakit report``: RESULTS.md's tables (and README.md's summary) from the shipped files.

One module per experiment file in ``experiments/`` (:mod:`table5`, :mod:`fig8`,
:mod:`paper_camera`, :mod:`why_retina`, :mod:`any_object` with :mod:`centre_probe`,
:mod:`tracking`), plus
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
import os
from dataclasses import dataclass, field
from pathlib import Path

from retinakit.errors import ConfigError

#: The report's modules, in the order their blocks are written.
MODULES = ("summary", "table5", "fig8", "paper_camera", "why_retina", "any_object", "tracking",
           "algos", "bench")
MODES = ("print", "write", "check")


@dataclass
class ReportConfig:
    """What ``retinakit report`` does.

    ``mode``: ``print`` the blocks, ``write`` them into RESULTS.md / README.md (and draw their
    figures into docs/results/), or ``check`` that the committed files already say exactly that.
    ``sections``: the report modules to do (:data:`MODULES`; empty: all).
    ``from_run``: an experiment's out_dir to read the artifacts from where it made them (its
    stages write each at its reference's path, e.g. ``results/zoo/...``), the shipped files
    for the rest; empty: the shipped files only (what RESULTS.md is checked against).

    As an experiment's ``report`` stage (inputs ``after``: the stages whose artifacts it
    follows, so that it runs after them and again when they change), ``print`` writes the
    blocks to the stage's ``out`` alone, ``write`` also into RESULTS.md / README.md, and
    ``check`` fails where those differ."""

    mode: str = "check"
    sections: list[str] = field(default_factory=list)
    from_run: str = ""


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
    from retinakit.report.blocks import reading_run

    if config.mode not in MODES:
        raise ConfigError(f"report: mode {config.mode!r} is not one of {', '.join(MODES)}")
    if config.from_run and not Path(config.from_run).is_dir():
        raise ConfigError(f"report: from_run {config.from_run}: no such folder (an "
                          "experiment's out_dir)")
    with reading_run(config.from_run or None):
        return _report(config)


def _report(config: ReportConfig) -> ReportResult:
    from retinakit.report.blocks import ROOT, block_diff, replace_block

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


def run_report_stage(config: ReportConfig, out: str | os.PathLike) -> ReportResult:
    """The ``report`` stage of an experiment: the blocks of ``config.sections`` into ``out``
    (markdown), written into RESULTS.md / README.md too under ``mode="write"``; under
    ``mode="check"`` a ConfigError names the blocks those files do not say as given."""
    from retinakit.report.blocks import reading_run

    with reading_run(config.from_run or None):
        texts = [block.text() for block in report_blocks(config.sections)]
    result = ReportResult(blocks=[], changed=[], diffs=[])
    if config.mode != "print":
        result = report(config)
        if config.mode == "check" and result.changed:
            raise ConfigError(f"report: not what the shipped files give: "
                              f"{', '.join(result.changed)}; run `retinakit report --write`")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n\n".join(texts) + "\n")
    return result
