"""RESULTS.md's tables and README.md's summary are what the shipped files give: `retinakit
report --check` regenerates every block from results/ and model_cards/ and finds the committed
files byte for byte; every table names the experiment file that makes it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from retinakit.errors import ConfigError
from retinakit.report import MODULES, ReportConfig, report, report_blocks
from retinakit.report.blocks import Block, block_diff, replace_block

ROOT = Path(__file__).resolve().parents[1]


def test_every_block_regenerates_from_shipped_files():
    result = report(ReportConfig(mode="check"))
    assert result.changed == [], "\n".join(result.diffs)
    assert len(result.blocks) == len(report_blocks()) >= len(MODULES)


def test_the_command_checks_them_too():
    res = subprocess.run([sys.executable, "-m", "retinakit_cli.main", "report", "--check"],
                         cwd=ROOT, capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "blocks up to date" in res.stdout


def test_every_table_names_the_experiment_file_that_makes_it():
    """Each block that holds a table says which experiments/*.yaml made its artifacts (or, for
    the benchmarks, the make target), and that file exists."""
    for block in report_blocks():
        text = block.text()
        if "| --- |" not in text:
            continue
        if block.name == "bench tables":
            assert "make bench-record" in text
            continue
        if block.name in ("summary", "glance", "algos tables"):
            continue  # a column per row / its own runs (checked below)
        named = [w.strip("`*;.") for w in text.split() if w.startswith("experiments/")]
        assert named, block.name
        for path in named:
            assert (ROOT / path).suffix == ".yaml" and (ROOT / path).is_file(), path
    summary = next(b for b in report_blocks(["summary"]) if b.name == "summary").text()
    rows = [r for r in summary.splitlines() if r.startswith("| ") and "---" not in r][1:]
    assert rows and all("](experiments/" in r for r in rows)
    for row in rows:
        path = row.split("](", 1)[1].split(")", 1)[0]
        assert (ROOT / path).is_file(), path


def test_results_md_opens_with_the_summary_table():
    text = (ROOT / "RESULTS.md").read_text()
    assert text.index("<!-- summary: begin -->") < text.index("## Table V")
    readme = (ROOT / "README.md").read_text()
    block = next(b for b in report_blocks(["summary"]) if b.target == "README.md")
    assert block.text() in readme


def test_check_fails_when_a_cell_was_edited_by_hand(tmp_path):
    """The check compares the block with the file, so an edited number is caught; a write puts
    the block back and leaves the prose around it."""
    block = Block("t tables", lambda: "| a | 0.159 |")
    path = tmp_path / "RESULTS.md"
    path.write_text(f"prose\n{block.text()}\nmore prose\n")
    assert block_diff(path, block.begin, block.end, block.text()) == ""
    edited = Block("t tables", lambda: "| a | 0.160 |")
    diff = block_diff(path, block.begin, block.end, edited.text())
    assert "-| a | 0.159 |" in diff and "+| a | 0.160 |" in diff
    assert replace_block(path, edited.begin, edited.end, edited.text())
    assert path.read_text() == f"prose\n{edited.text()}\nmore prose\n"
    assert not replace_block(path, edited.begin, edited.end, edited.text())


def test_a_missing_block_or_section_is_one_error_line(tmp_path):
    path = tmp_path / "RESULTS.md"
    path.write_text("no markers here\n")
    block = Block("t tables", lambda: "x")
    with pytest.raises(ConfigError, match="no '<!-- t tables: begin -->'"):
        block_diff(path, block.begin, block.end, block.text())
    with pytest.raises(ConfigError, match="no section 'tabel5'.*table5"):
        report(ReportConfig(sections=["tabel5"]))
    with pytest.raises(ConfigError, match="mode 'rewrite'"):
        report(ReportConfig(mode="rewrite"))


def test_the_algos_section_appears_only_with_its_runs(tmp_path, monkeypatch):
    """Issue #57's comparison reads results/algos/: until a run is there its block is empty;
    with (tiny) DDPG and TD3 runs (an agent, a training record) and Table V evaluations there,
    the section has their rows and TD3's verdict against DDPG's spread, and its figure is
    drawn."""
    from retinakit.agent.evaluate import EvaluateAgentConfig, evaluate_agent
    from retinakit.agent.train import TrainAgentConfig, train_agent
    from retinakit.report import algos, fig8

    runs = tmp_path / "algos"
    monkeypatch.setattr(algos, "RUNS", runs)
    monkeypatch.setattr(algos, "FIGURE", tmp_path / "algos_curves.png")
    assert algos.markdown() == ""
    assert algos.BLOCKS[0].text() == "<!-- algos tables: begin -->\n<!-- algos tables: end -->"
    for algo in ("ddpg", "td3"):  # DDPG's agent where a run trains it, TD3's record as shipped
        agent = (runs if algo == "ddpg" else tmp_path / "agents") / f"{algo}_seed0.h5"
        train_agent(TrainAgentConfig(algo=algo, steps=40, seeds=(0,), eval_every=20,
                                     eval_episodes=1, learning_starts=10, torch_threads=1), agent)
        if algo == "td3":
            fig8.extract(agent, runs)
        evaluate_agent(EvaluateAgentConfig(agent=str(agent), episodes=2), show_progress=False,
                       out=runs / f"tablev_{algo}_seed0.h5")
    text = algos.markdown()
    assert text.startswith("## TD3, SAC and DDPG")
    row = next(r for r in text.splitlines() if r.startswith("| td3_seed0 |"))
    assert "(not evaluated)" in row  # its best snapshot was not evaluated; its final agent was
    assert row.count("`") == 2
    verdict = next(r for r in text.splitlines() if r.startswith("| td3 | final | 1 |"))
    assert "within or better" in verdict or "worse" in verdict
    assert any(r.startswith("| ddpg | final | 1 |") and "(the reference)" in r
               for r in text.splitlines())
    algos.figure()
    assert (tmp_path / "algos_curves.png").stat().st_size > 10_000


def test_a_report_stage_reads_the_artifacts_its_run_made(tmp_path, monkeypatch):
    """An experiment's report stage prints its section from the artifacts the run made, each
    at its shipped path under out_dir, and from the shipped files for the rest; RESULTS.md is
    left alone under mode print, and a second run with nothing changed does nothing."""
    import json
    import shutil

    import h5py

    from retinakit.experiments import build_plan, decide, load_experiment, run_plan

    monkeypatch.chdir(ROOT)
    run = tmp_path / "run"
    made = run / "results" / "zoo" / "tablev_threshold.h5"
    made.parent.mkdir(parents=True)
    shutil.copy(ROOT / "results" / "zoo" / "tablev_threshold.h5", made)
    with h5py.File(made, "r+") as fh:  # this run's threshold row scores otherwise
        metrics = json.loads(fh.attrs["metrics"])
        metrics["mean_reward"] = -0.5
        fh.attrs["metrics"] = json.dumps(metrics)
    path = tmp_path / "tiny.yaml"
    path.write_text(f"""name: tiny
description: the Table V section from one evaluation of this run
out_dir: {run}
stages:
  report:
    run: report
    inputs: {{after: [{made}]}}
    config: {{sections: [table5], mode: print, from_run: "${{out_dir}}"}}
""")
    before = (ROOT / "RESULTS.md").read_text()
    plan = build_plan(load_experiment(path))
    assert [s.instance.name for s in run_plan(plan, decide(plan))] == ["report"]
    text = (run / "report.md").read_text()
    threshold = next(r for r in text.splitlines() if r.startswith("| dynamics (colour"))
    assert "| -0.500 ± " in threshold
    oracle = next(r for r in text.splitlines() if r.startswith("| dynamics (oracle"))
    assert oracle in before  # not made by this run: the shipped file's row
    assert (ROOT / "RESULTS.md").read_text() == before
    assert run_plan(plan, decide(plan)) == []


def test_fig8_on_every_seed_reads_each_seeds_table_v_and_the_diagnostics(tmp_path, monkeypatch):
    """Issue #58's Fig. 8 block: a 3-seed training record (with the diagnostics train-agent
    keeps) and Table V of every seed's final agent and best snapshot give the per-seed table,
    the targets and, for a seed counted as collapsed, its diagnostics at its best point against
    the end, and the diagnostics picture is drawn from the shipped record alone."""
    import json
    import shutil

    from retinakit.agent.evaluate import EvaluateAgentConfig, evaluate_agent
    from retinakit.agent.train import TrainAgentConfig, train_agent
    from retinakit.report import fig8, fig8_seeds

    fig8_dir, algos_dir = tmp_path / "fig8", tmp_path / "algos"
    monkeypatch.setattr(fig8_seeds, "FIG8", fig8_dir)
    monkeypatch.setattr(fig8_seeds, "ALGOS", algos_dir)
    monkeypatch.setattr(fig8_seeds, "COLLAPSE_FIGURE", tmp_path / "collapse.png")
    monkeypatch.setattr(fig8_seeds, "SETTLED_FROM", 0)
    assert fig8_seeds.state_run("features_resnet128_retina") is None
    assert "(not run on seeds 0, 1, 2)" in "\n".join(fig8_seeds.table())
    agent = tmp_path / "agents" / "features_resnet128_retina.h5"
    train_agent(TrainAgentConfig(steps=40, seeds=(0, 1, 2), eval_every=20, eval_episodes=1,
                                 learning_starts=10, torch_threads=1), agent)
    record = json.loads(fig8.extract(agent, fig8_dir).read_text())
    assert set(record["diagnostics"]) == {"seed_0", "seed_1", "seed_2"}
    assert record["diagnostics"]["seed_0"]["steps"] and "q_mean" in record["diagnostics"]["seed_0"]
    algos_dir.mkdir()
    for i, seed in enumerate(fig8_seeds.SEEDS):
        for kind in ("final", "best"):
            out = fig8_seeds._evaluation_path("features_resnet128_retina", kind, seed)
            evaluate_agent(EvaluateAgentConfig(agent=str(agent), episodes=1, agent_seed=seed,
                                               snapshot=kind), show_progress=False, out=out)
            shutil.copy(out, fig8_seeds._evaluation_path("dynamics", kind, seed))
        one = {**record, "seeds": {f"seed_{seed}": record["seeds"][f"seed_{seed}"]},
               "curve": {**record["curve"], "rewards": [record["curve"]["rewards"][i]]},
               "diagnostics": {f"seed_{seed}": record["diagnostics"][f"seed_{seed}"]}}
        (algos_dir / f"training_ddpg_seed{seed}.json").write_text(json.dumps(one))
    rows = fig8_seeds.table()
    best = next(r for r in rows if "ResNet128" in r and "best snapshot (at" in r)
    assert best.count("%") == 4 and " ± " in best  # three seeds, and the mean over them
    measured = [r for r in fig8_seeds.targets() if "ResNet128" in r]
    assert len(measured) == 2 and all("against" in r and "(seed " in r for r in measured)
    monkeypatch.setattr(fig8_seeds, "COLLAPSE_DROP", -1e9)  # every seed counts as collapsed
    text = "\n".join(fig8_seeds.findings())
    assert text.count("(**collapse**)") == 6 and "Q(s, a)" in text and "->" in text
    fig8_seeds.figure()
    assert (tmp_path / "collapse.png").stat().st_size > 10_000
    assert "not run" not in fig8_seeds.summary_cell("features_resnet128_retina", "best")
