"""Settings that follow an artifact (``--like ARTIFACT`` on every stage command, #54).

:func:`like_settings` reads what an artifact records (its config, its attributes, and the
configs of its parents where they are still found) and returns the settings a stage made "like
it" should use, under the config-field names the stages share:

- ``width``, ``height``: the camera image size;
- ``retina``: an artifact that holds the retina (a retina artifact, or a vision model, which
  carries its own), ``scale``: the cortical scale, ``nodes``, ``retina_seed``, ``lens_width``:
  how the retina was built; ``size``: the cortical image size (width, height), for the downscale
  baseline;
- ``object``, ``object_scale``, ``label_centre``, ``colour``, ``randomise``, ``table``: the
  scene of the data;
- ``arch``: a vision model's architecture; ``vision`` and ``locator``: a vision model as the
  locator (an agent's or an evaluation's, or the model itself).

A stage takes the fields its config has; flags given on the command line override them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

#: The scene settings ``collect`` records and ``scene``/``evaluate`` take.
SCENE_FIELDS = ("object", "object_scale", "label_centre", "colour", "randomise", "table")
#: How many generations of parents are searched for the data's scene.
_MAX_DEPTH = 4


def _scene(config: dict[str, Any], labelled: bool = True) -> dict[str, Any]:
    """The scene settings a stage's config records; data (``labelled``: collect's, evaluate's)
    that records an object but no label centre was made before labels had a choice: the
    bounding box's centre."""
    scene = {k: config[k] for k in SCENE_FIELDS if k in config}
    if labelled and "object" in scene and "label_centre" not in scene:
        from retinakit.sim.centre import LEGACY_LABEL_CENTRE

        scene["label_centre"] = LEGACY_LABEL_CENTRE
    return scene


def _parents_scene(info: Any, path: Path, depth: int) -> dict[str, Any]:
    """The scene of the first parent (images or cortical data) whose record says it."""
    from retinakit.artifacts import locate_parent

    if depth >= _MAX_DEPTH:
        return {}
    for record in info.parents:
        if record.get("kind") not in ("images", "cortical"):
            continue
        found = locate_parent(record, path.parent)
        if found is not None:
            scene = _settings(found, depth + 1)
            scene = {k: v for k, v in scene.items() if k in SCENE_FIELDS}
            if scene:
                return scene
    return {}


def _retina_settings(config: dict[str, Any], attrs: dict[str, Any]) -> dict[str, Any]:
    """What ``retina build`` takes from a retina's config (RetinaConfig) and attributes."""
    out = {"width": int(config["image_width"]), "height": int(config["image_height"])}
    if config.get("seed") is not None:
        out["retina_seed"] = int(config["seed"])  # not a stage's own seed
    if config.get("lens_width") is not None:
        out["lens_width"] = float(config["lens_width"])
    source = str(config.get("source", ""))
    if "nodes" in attrs:
        out["nodes"] = int(attrs["nodes"])
    elif source.startswith("shipped:") and source.endswith("k"):  # shipped:8k, shipped:50k
        out["nodes"] = int(source[len("shipped:"):-1]) * 1000
    return out


def _carried_retina(path: Path) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """The config and attributes of the retina a vision model carries, None when it has none."""
    import h5py

    with h5py.File(path, "r") as fh:
        if "retina" not in fh:
            return None
        attrs = dict(fh["retina"].attrs)
    return json.loads(attrs.pop("retina_config")), attrs


def _settings(path: Path, depth: int = 0) -> dict[str, Any]:
    from retinakit.artifacts import read_info

    info = read_info(path)
    config, attrs = dict(info.config or {}), dict(info.attrs or {})
    out: dict[str, Any] = {}
    if "image_width" in attrs and "image_height" in attrs:
        out["width"], out["height"] = int(attrs["image_width"]), int(attrs["image_height"])
    if "cortical_width" in attrs and "cortical_height" in attrs:
        out["size"] = (int(attrs["cortical_width"]), int(attrs["cortical_height"]))
    if info.kind == "retina":
        out.update(_retina_settings(config, attrs))
        out["scale"] = float(config.get("cortical_scale", 1.0))
        out["retina"] = str(path)
    elif info.kind == "images":
        out.update(width=int(config.get("width", 0)) or None,
                   height=int(config.get("height", 0)) or None, **_scene(config))
    elif info.kind == "cortical":
        if attrs.get("transform", config.get("transform")) == "retina":
            out["scale"] = float(attrs.get("cortical_scale", config.get("scale", 1.0)))
            from retinakit.artifacts import locate_parent

            retina = next((r for r in info.parents if r.get("kind") == "retina"), None)
            located = None if retina is None else locate_parent(retina, path.parent)
            if located is not None:
                out["retina"] = str(located)
        out.update(_scene(config) or _parents_scene(info, path, depth))
    elif info.kind == "vision_model":
        if attrs.get("transform") == "retina":
            carried = _carried_retina(path)
            if carried is not None:
                out.update(_retina_settings(*carried))
                out["retina"] = str(path)  # it carries its retina (retinakit.vision.store)
            out["scale"] = float(attrs.get("cortical_scale", 1.0))
        if "architecture" in attrs:
            out["arch"] = str(attrs["architecture"])
        out["vision"], out["locator"] = str(path), "vision"
        out.update(_parents_scene(info, path, depth))
    elif info.kind in ("agent", "evaluation"):
        vision = config.get("vision")
        if vision and Path(str(vision)).is_file() and depth < _MAX_DEPTH:
            out.update(_settings(Path(str(vision)), depth + 1))
        for key in ("width", "height", "locator", "vision"):
            if config.get(key) is not None:
                out[key] = config[key]
        out.update(_scene(config, labelled=info.kind == "evaluation"))
    return {k: v for k, v in out.items() if v is not None}


def like_settings(path: str | Path) -> dict[str, Any]:
    """The settings a stage made like the artifact at ``path`` takes (see the module
    docstring); an unreadable file is a one-line ArtifactError."""
    settings = _settings(Path(path))
    if isinstance(settings.get("colour"), list):
        settings["colour"] = tuple(settings["colour"])
    if isinstance(settings.get("randomise"), list):
        settings["randomise"] = tuple(settings["randomise"])
    return settings


def describe(settings: dict[str, Any]) -> str:
    """One line of what ``--like`` took, for the command's log."""
    return ", ".join(f"{k} {json.dumps(v) if not isinstance(v, str) else v}"
                     for k, v in settings.items())
