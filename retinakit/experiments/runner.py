"""Running a plan: the stages that must run, in order (``local``) or fanned out over a Ray
cluster as their inputs are ready (``ray``), with a view of the plan's stages as they go.

Each stage is the library's own function (:mod:`retinakit.experiments.stages`), called with
``on_existing`` as :func:`retinakit.experiments.plan.decide` chose: a missing or interrupted
output is resumed (resumable stages continue their partial file, so a run killed at any moment
and started again ends with the contents of an uninterrupted one), a stale finished one is
replaced (the old file stays in place until the new one is whole). The resolved experiment is
written beside the run first, as ``<out_dir>/config.yaml``.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from retinakit.artifacts import OnExisting
from retinakit.backends import LOCAL, Backend
from retinakit.errors import ConfigError, RetinakitError
from retinakit.experiments.plan import RESOLVED_NAME, Plan, Step, write_lineage
from retinakit.experiments.stages import KINDS, StageCall


def write_resolved(plan: Plan) -> Path:
    """``<out_dir>/config.yaml``: the experiment as this run read it (``-p`` overrides merged,
    its name and out_dir written out), so that ``retinakit run`` on it repeats the run."""
    from omegaconf import OmegaConf

    exp = plan.experiment
    conf = OmegaConf.merge(exp.conf, {"name": exp.name, "out_dir": str(exp.out_dir)})
    path = exp.out_dir / RESOLVED_NAME
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(OmegaConf.to_yaml(conf))
    os.replace(tmp, path)
    return path


def _call(step: Step, on_existing: OnExisting, backend: Backend) -> None:
    inst = step.instance
    inst.kind.run(StageCall(inst.config, inst.out, inst.inputs, on_existing, backend))


def run_step(step: Step, backend: Backend = LOCAL) -> None:
    """Run one stage as the plan chose. A partial run made with other options (its config
    changed since it was interrupted) cannot be continued: it is started again."""
    inst = step.instance
    try:
        _call(step, step.on_existing, backend)
    except ConfigError:
        if step.on_existing is not OnExisting.RESUME or not inst.kind.partial(inst.out).exists():
            raise
        # (a ConfigError of another cause comes back from the new start, in its own words)
        print(f"{inst.name}: its interrupted run was started with other options; starting "
              "again", file=sys.stderr, flush=True)
        _call(step, OnExisting.FORCE if inst.out.exists() else OnExisting.RESTART, backend)


def _remote_step(step: Step, cwd: str) -> None:
    """A Ray task: one stage, its own work in this worker's process."""
    os.chdir(cwd)
    run_step(step)


# ------------------------------------------------------------------------------------------
# The view
# ------------------------------------------------------------------------------------------


@dataclass
class _Row:
    status: str  # pending, running, done, skipped, failed
    note: str
    started: float = 0.0


@dataclass
class PlanView:
    """The plan's stages with their state: a live table on a terminal, plain lines otherwise."""

    steps: Sequence[Step]
    console: Any = None
    rows: dict[str, _Row] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from retinakit.progress import console

        self.console = self.console or console
        self.live = None
        for step in self.steps:
            self.rows[step.instance.name] = _Row("pending" if step.run else "skipped",
                                                 step.reason)
        self.total = sum(1 for s in self.steps if s.run)
        self.finished = 0

    def table(self) -> Any:
        from rich.table import Table

        styles = {"pending": "dim", "running": "bold yellow", "done": "green",
                  "skipped": "dim", "failed": "bold red"}
        table = Table(title=f"{self.finished} of {self.total} stages run", title_justify="left")
        for col in ("stage", "state", "why / how long"):
            table.add_column(col)
        for name, row in self.rows.items():
            table.add_row(name, row.status, row.note, style=styles[row.status])
        return table

    def __enter__(self) -> PlanView:
        if self.console.is_terminal:
            from rich.live import Live

            self.live = Live(self.table(), console=self.console, refresh_per_second=2)
            self.live.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.live is not None:
            self.live.update(self.table())
            self.live.__exit__(*exc)

    def _update(self, name: str, line: str) -> None:
        if self.live is not None:
            self.live.update(self.table())
        else:
            self.console.print(line)

    def start(self, step: Step) -> None:
        row = self.rows[step.instance.name]
        row.status, row.started = "running", time.monotonic()
        self._update(step.instance.name, f"[{self.finished + 1}/{self.total}] run "
                                         f"{step.instance.name}: {step.reason}")

    def done(self, step: Step) -> None:
        row = self.rows[step.instance.name]
        self.finished += 1
        row.status, row.note = "done", f"{time.monotonic() - row.started:.1f} s"
        self._update(step.instance.name, f"[{self.finished}/{self.total}] done "
                                         f"{step.instance.name} ({row.note})")

    def failed(self, step: Step) -> None:
        row = self.rows[step.instance.name]
        row.status = "failed"
        self._update(step.instance.name, f"failed {step.instance.name}")


# ------------------------------------------------------------------------------------------
# Running
# ------------------------------------------------------------------------------------------


def _finish(plan: Plan, step: Step) -> None:
    if not step.instance.kind.writes_artifact:
        write_lineage(plan, step.instance)


def _run_local(plan: Plan, steps: Sequence[Step], view: PlanView) -> None:
    for step in steps:
        if not step.run:
            continue
        view.start(step)
        try:
            run_step(step)
        except BaseException:
            view.failed(step)
            raise
        _finish(plan, step)
        view.done(step)


def _ray_error(exc: BaseException) -> BaseException:
    """The stage's own error out of Ray's wrapper (one line for a RetinakitError)."""
    cause = getattr(exc, "cause", None)
    return cause if isinstance(cause, BaseException) else exc


def _run_ray(plan: Plan, steps: Sequence[Step], view: PlanView, address: str | None) -> None:
    from retinakit.backends import connect

    ray = connect(Backend(name="ray", address=address))
    task = ray.remote(num_cpus=1, max_retries=0)(_remote_step)
    todo = {s.instance.name: s for s in steps if s.run}
    runs = set(todo)  # a stage waits for those of its inputs that run, not for skipped ones
    done: set[str] = set()
    running: dict[Any, Step] = {}
    cwd = os.getcwd()
    try:
        while todo or running:
            for name in [n for n, s in todo.items()
                         if all(d in done or d not in runs for d in s.instance.deps)]:
                step = todo.pop(name)
                view.start(step)
                running[task.remote(step, cwd)] = step
            ready, _ = ray.wait(list(running), num_returns=1)
            step = running.pop(ready[0])
            try:
                ray.get(ready[0])
            except Exception as exc:  # noqa: BLE001 - Ray wraps the stage's error
                view.failed(step)
                raise _ray_error(exc) from None
            _finish(plan, step)
            done.add(step.instance.name)
            view.done(step)
    finally:
        for ref in running:
            ray.cancel(ref, force=True)


def run_plan(plan: Plan, steps: Sequence[Step], *, backend: str = "local",
             ray_address: str | None = None, console: Any = None) -> list[Step]:
    """Run the steps that must run (``backend`` "ray": independent stages at once, each a Ray
    task); returns the steps that ran."""
    if backend not in ("local", "ray"):
        raise ConfigError(f"--backend: expected local or ray, found {backend!r}")
    write_resolved(plan)
    ran = [s for s in steps if s.run]
    with PlanView(steps, console) as view:
        if backend == "ray" and ran:
            _run_ray(plan, steps, view, ray_address)
        else:
            _run_local(plan, steps, view)
    return ran


#: The headline metrics of an evaluation, by its subject's kind, for the table after a run.
HEADLINES = {
    "agent": (("mean_reward", "std_reward", "reward {:.3f} ± {:.3f}"),
              ("success_rate", None, "centred {:.0%}"),
              ("final_error_px_mean", None, "final error {:.1f} px")),
    "vision_model": (("mean_error_px", None, "mean error {:.2f} px"),
                     ("median_error_px", None, "median {:.2f} px"), ("mse", None, "MSE {:.5f}")),
}


def results(plan: Plan) -> list[tuple[str, str]]:
    """(stage, headline metrics) of every evaluation the plan's stages have written, in plan
    order: what a run shows at its end (Table V's reward, a locator's pixel error)."""
    import h5py

    from retinakit.artifacts import read_info

    rows = []
    for inst in plan.instances.values():
        if not inst.kind.writes_artifact or not inst.out.is_file():
            continue
        try:
            if read_info(inst.out).kind != "evaluation":
                continue
            with h5py.File(inst.out, "r") as fh:
                metrics = json.loads(fh.attrs.get("metrics", "{}"))
        except (RetinakitError, OSError, ValueError):
            continue
        kind = "vision_model" if "mean_error_px" in metrics else "agent"
        parts = []
        for key, std, text in HEADLINES[kind]:
            if isinstance(metrics.get(key), (int, float)):
                values = [metrics[key]] + ([metrics.get(std, 0.0)] if std else [])
                parts.append(text.format(*values))
        if parts:
            rows.append((inst.name, ", ".join(parts)))
    return rows


__all__ = ["KINDS", "PlanView", "results", "run_plan", "run_step", "write_resolved"]
