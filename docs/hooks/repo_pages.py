"""mkdocs hook: pages generated at build time from the code and the repository's files, so they
cannot drift from what they describe.

- ``concepts/artifacts/<kind>.md``: one page per artifact kind, its datasets and attributes,
  from :mod:`retinakit.artifact_schema` (which ``tests/test_artifact_schema.py`` checks against
  real files);
- ``concepts/zoo.md``: every model of ``model_cards/`` (its index ``zoo.json`` and each card's
  "How to get started"), with its replay strip;
- ``results.md``: RESULTS.md, its images taken from ``docs/`` and links to other repository
  files left as plain text (the site holds only ``docs/``);

and, in any page, the tables it marks with ``<!-- NAME -->`` (:func:`on_page_markdown`).
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

ARTIFACT_PAGES = "concepts/artifacts"
ZOO_PAGE = "concepts/zoo.md"
RESULTS_PAGE = "results.md"


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def artifact_page(kind: str) -> str:
    """The Markdown page of one artifact kind."""
    from retinakit.artifact_schema import schema_of
    from retinakit.artifacts import SCHEMA_VERSIONS

    schema = schema_of(kind)
    lines = [f"# `{kind}`", "", schema.summary, "",
             f"- **Written by**: {schema.written_by}.",
             f"- **Schema version**: {SCHEMA_VERSIONS[kind]}.",
             f"- **Parents**: {schema.parents}.",
             f"- **Letters**: {schema.letters}.", "",
             "Generated from `retinakit/artifact_schema.py` when the site is built; "
             "`tests/test_artifact_schema.py` checks it against files the stages write. "
             "`retinakit inspect FILE` shows a file's own.", "",
             "## Datasets", "", "| path | type | shape | what it holds | present |",
             "| --- | --- | --- | --- | --- |"]
    for e in schema.datasets:
        lines.append(f"| `{e.path}` | {e.dtype} | {e.shape} | {_cell(e.what)} | "
                     f"{_cell(e.when) or 'always'} |")
    lines += ["", "## Root attributes", "",
              "Besides [those of every artifact](index.md#root-attributes-of-every-artifact):", "",
              "| name | type | what it holds | present |", "| --- | --- | --- | --- |"]
    for e in schema.attributes:
        lines.append(f"| `{e.path}` | {e.dtype} | {_cell(e.what)} | {_cell(e.when) or 'always'} |")
    return "\n".join(lines) + "\n"


def common_attributes_table() -> str:
    """The table of the root attributes every artifact has (for the artifacts index page)."""
    from retinakit.artifact_schema import COMMON_ATTRIBUTES

    lines = ["| name | type | what it holds | present |", "| --- | --- | --- | --- |"]
    lines += [f"| `{e.path}` | {e.dtype} | {_cell(e.what)} | {_cell(e.when) or 'always'} |"
              for e in COMMON_ATTRIBUTES]
    return "\n".join(lines)


def _card_section(card: str, heading: str) -> str:
    match = re.search(rf"^## {re.escape(heading)}\n(.*?)(?=^## |\Z)", card, re.S | re.M)
    return match.group(1).strip() if match else ""


def _metric(value) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def zoo_page() -> tuple[str, list[tuple[str, Path]]]:
    """The zoo page and the replay strips it shows (site path, file)."""
    index = json.loads((ROOT / "model_cards" / "zoo.json").read_text())["models"]
    images = []
    lines = ["# The zoo", "",
             "`model_cards/` ships trained models with their cards, so that everything on this "
             "page works offline: `retinakit zoo list` lists them, `retinakit zoo get NAME --out "
             "models/` copies one (and its card) into a folder. A vision model carries its "
             "retina, so it runs on camera images with no other file; a zoo agent is "
             "inference-only (its primary seed's actor and state normaliser, and a features "
             "agent's ResNet). `retinakit zoo push NAME --to DIR` writes a Hugging Face model "
             "folder, which `retinakit zoo get DIR` (or a Hub repo at a pinned `--revision`) "
             "loads back.", "",
             "Generated from `model_cards/zoo.json` and the cards when the site is built.", "",
             "| model | kind | what it is | headline metrics |", "| --- | --- | --- | --- |"]
    for m in index:
        metrics = ", ".join(f"{k} {_metric(v)}" for k, v in m["metrics"].items()
                            if not k.endswith("_std"))
        first = re.split(r"(?<!Fig)\. ", m["description"].split(";")[0])[0]
        lines.append(f"| [`{m['name']}`](#{m['name']}) | {m['kind']} | {_cell(first)} | "
                     f"{metrics} |")
    for m in index:
        card = (ROOT / "model_cards" / m["card"]).read_text()
        lines += ["", f"## {m['name']}", "", m["description"].rstrip(".") + ".", "",
                  _card_section(card, "How to get started")]
        strip = ROOT / "model_cards" / m["name"] / "replay.png"
        if strip.exists():
            site = f"concepts/zoo/{m['name']}_replay.png"
            images.append((site, strip))
            lines += ["", f"![{m['name']}: its first replay episode, step by step]"
                          f"(zoo/{m['name']}_replay.png)"]
        lines += ["", f"Its card, with the training data, hyperparameters, evaluations and the "
                      f"command that trained it: `model_cards/{m['card']}` (or "
                      f"`models/{m['name']}.md` after `zoo get`)."]
    return "\n".join(lines) + "\n", images


def results_page() -> str:
    """RESULTS.md for the site: images from docs/, other repository links as plain text."""
    text = (ROOT / "RESULTS.md").read_text()

    def link(match: re.Match) -> str:
        bang, label, target = match.group(1), match.group(2), match.group(3)
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            return match.group(0)
        if target.startswith("docs/"):
            return f"{bang}[{label}]({target[len('docs/'):]})"
        return label if label.startswith("`") else f"`{label}`"

    return re.sub(r"(!?)\[([^\]]*)\]\(([^)\s]+)\)", link, text)


def on_files(files, config):  # noqa: ARG001 - mkdocs hook signature
    from mkdocs.structure.files import File

    from retinakit.artifact_schema import SCHEMAS

    for kind in SCHEMAS:
        files.append(File.generated(config, f"{ARTIFACT_PAGES}/{kind}.md",
                                    content=artifact_page(kind)))
    page, images = zoo_page()
    files.append(File.generated(config, ZOO_PAGE, content=page))
    for site, path in images:
        files.append(File.generated(config, site, abs_src_path=str(path)))
    files.append(File.generated(config, RESULTS_PAGE, content=results_page()))
    return files


def _sets_table(sets: dict[str, str], head: str) -> str:
    lines = [f"| {head} | what it holds |", "| --- | --- |"]
    return "\n".join(lines + [f"| `{name}` | {_cell(what)} |" for name, what in sets.items()])


def on_page_markdown(markdown, page, config, files):  # noqa: ARG001 - mkdocs hook signature
    """Tables a page marks (``<!-- NAME -->``) filled from the code: the common attributes of
    artifacts, the object and table-top sets, the randomisation factors."""
    from retinakit.sim.appearance import FACTORS, TABLE_SETS
    from retinakit.sim.objects import BUILTINS, SETS

    tables = {
        "<!-- common attributes -->": common_attributes_table,
        "<!-- object sets -->": lambda: _sets_table(SETS, "set"),
        "<!-- table sets -->": lambda: _sets_table(TABLE_SETS, "set"),
        "<!-- builtin objects -->": lambda: ", ".join(f"`{b}`" for b in BUILTINS),
        "<!-- randomise factors -->": lambda: ",".join(FACTORS),
    }
    for marker, make in tables.items():
        if marker in markdown:
            markdown = markdown.replace(marker, make())
    return markdown
