"""The shipped zoo cards: portable (no folder of the machine that made them), made by the current
generator, and their "How to get started" runs each model on what it is for."""

from __future__ import annotations

import re
import shlex
import shutil

import pytest
from typer.testing import CliRunner

from retinakit.artifacts import read_info
from retinakit.zoo.cards import (
    LOCATOR_AGENT,
    UNSEEN_OBJECTS,
    card_sections,
    parent_chain,
    portable,
    portable_text,
    recorded_parent_summaries,
    training_objects,
)
from retinakit.zoo.registry import list_models, refresh_card, zoo_dir
from retinakit_cli.main import app

runner = CliRunner()
ENTRIES = list_models()
#: An absolute path as it would appear in a card: after a space, quote, backtick or bracket.
ABSOLUTE = re.compile(r"""(?:^|[\s"'`(\[=])(?:/[A-Za-z0-9_.~-]|~/|[A-Za-z]:[\\/])""", re.M)


def card_text(entry) -> str:
    return (zoo_dir() / entry.card).read_text()


def get_started_commands(card: str) -> list[list[str]]:
    """The shell commands of a card's "How to get started" block, continuation lines joined."""
    block = card_sections(card)["How to get started"].split("```bash\n", 1)[1].split("```", 1)[0]
    joined = block.replace("\\\n", " ")
    return [shlex.split(line, comments=True) for line in joined.splitlines() if line.strip()]


def option(argv: list[str], name: str) -> str | None:
    return argv[argv.index(name) + 1] if name in argv else None


def test_the_zoo_has_its_cards():
    assert {e.kind for e in ENTRIES} == {"vision_model", "agent"} and len(ENTRIES) >= 8


@pytest.mark.parametrize("entry", ENTRIES, ids=[e.name for e in ENTRIES])
def test_a_shipped_card_names_no_absolute_path(entry):
    found = [m.group(0) for m in ABSOLUTE.finditer(card_text(entry))]
    assert not found, f"{entry.card}: absolute paths {found}"


@pytest.mark.parametrize("entry", ENTRIES, ids=[e.name for e in ENTRIES])
def test_get_started_runs_the_model_on_what_it_is_for(entry):
    """A vision model steers the zoo's dynamics agent as its locator on the objects it was
    trained for (objects it never saw, for the any-object model), at its camera size; an agent
    runs on the object it was trained on. Never a locator card run with the oracle."""
    commands = get_started_commands(card_text(entry))
    evaluate = [c for c in commands if c[:2] == ["retinakit", "evaluate"]]
    assert len(evaluate) == 1, commands
    argv = evaluate[0]
    assert ["retinakit", "zoo", "get", entry.name, "--out", "models/"] in commands
    info = read_info(zoo_dir() / entry.checkpoint)
    if entry.kind == "vision_model":
        assert ["retinakit", "zoo", "get", LOCATOR_AGENT, "--out", "models/"] in commands
        assert argv[2] == f"models/{LOCATOR_AGENT}.h5"
        assert option(argv, "--locator") == "vision"
        assert option(argv, "--vision") == f"models/{entry.name}.h5"
        expected = training_objects(parent_chain(info), recorded_parent_summaries(info))
        assert option(argv, "--object") == expected
        randomised = "anyobject" in entry.name
        assert (expected == UNSEEN_OBJECTS) == randomised
        assert option(argv, "--width") == str(info.attrs["image_width"])
        assert option(argv, "--height") == str(info.attrs["image_height"])
    else:
        assert argv[2] == f"models/{entry.name}.h5"
        assert option(argv, "--locator") in (None, info.config.get("locator"))
        assert option(argv, "--object") == (info.config.get("object") or "cube")


def test_the_any_object_cards_get_started_runs(tmp_path, monkeypatch):
    """The any-object locator's get-started commands, as a user pastes them (one episode)."""
    entry = next(e for e in ENTRIES if e.name == "resnet64_retina_anyobject")
    monkeypatch.chdir(tmp_path)
    for argv in get_started_commands(card_text(entry)):
        if argv[1] == "export":
            continue
        if argv[1] == "evaluate":
            argv[argv.index("--episodes") + 1] = "1"
            assert option(argv, "--fixations") == "25"  # as the card's evaluations ran it
        result = runner.invoke(app, argv[1:])
        assert result.exit_code == 0, result.output
    assert "success" in result.output.lower() or "reward" in result.output.lower()


def test_shipped_cards_are_what_the_generator_makes(tmp_path):
    """`scripts/zoo_cards.py` (refresh_card) was run: making every card again changes nothing."""
    root = tmp_path / "zoo"
    shutil.copytree(zoo_dir(), root)
    for entry in ENTRIES:
        refresh_card(entry.name, root)
        assert (root / entry.card).read_text() == card_text(entry), entry.name


def test_portable_cuts_absolute_paths_to_their_names():
    assert portable("/home/me/runs/a.h5") == "a.h5"
    assert portable({"data": "C:\\runs\\b.h5", "n": [1, "~/c.h5"], "rel": "runs/d.h5"}) == {
        "data": "b.h5", "n": [1, "c.h5"], "rel": "runs/d.h5"}
    assert portable_text('Protocol: `{"model": "/tmp/x/m.h5", "speed": "5 cm/s"}` (/a/b)') == (
        'Protocol: `{"model": "m.h5", "speed": "5 cm/s"}` (b)')
