"""Library functions behind ``retinakit retina build`` and ``retinakit retina import``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from retinakit.artifacts import OnExisting, guard_output
from retinakit.config import require
from retinakit.retina.cortical import CorticalRules
from retinakit.retina.interop import DEFAULT_CENTRES, check_centres
from retinakit.retina.receptive_fields import FieldRules
from retinakit.retina.retina import Retina, retinavision_fixation
from retinakit.retina.tessellation import (
    SHIPPED,
    TESSELLATION_DIR,
    SSNNConfig,
    generate_ssnn,
    load_tessellation,
    shipped_card,
)


@dataclass(frozen=True)
class RetinaBuildConfig:
    """Options of ``retinakit retina build``."""

    #: Where the retina artifact is written.
    out: str
    #: Number of SSNN nodes (the paper: 50000).
    nodes: int = 50000
    #: Tessellation seed.
    seed: int = 0
    #: SSNN iterations when the tessellation has to be generated.
    iterations: int = 20000
    #: Image size the retina samples.
    width: int = 1280
    height: int = 800
    #: Fixation (column, row) in px; None = the geometric image centre ((W - 1) / 2,
    #: (H - 1) / 2): the lens is symmetric about the image (``retina import`` differs, see
    #: RetinaImportConfig).
    fixation_x: float | None = None
    fixation_y: float | None = None
    #: Cortical image size factor stored with the retina (convert can override it).
    scale: float = 1.0
    #: A tessellation file (.npy/.npz/.mat) to use instead of the SSNN.
    tessellation: str | None = None
    #: Lens width in px (None: smallest central dist_5 = 1 px, the DESIGN rule).
    lens_width: float | None = None


def shipped_name(nodes: int, seed: int, iterations: int) -> str | None:
    """The shipped tessellation generated with these parameters, if any."""
    card = shipped_card()
    for name, entry in card.items():
        cfg = entry.get("config", {})
        if (cfg.get("nodes"), cfg.get("seed"), cfg.get("iterations")) == (nodes, seed, iterations) \
                and (TESSELLATION_DIR / SHIPPED.get(name, "-")).exists():
            return name
    return None


def build_retina(config: RetinaBuildConfig, *, show_progress: bool = True,
                 on_existing: OnExisting | str = OnExisting.REFUSE) -> tuple[Path, Retina]:
    """Build a retina (shipped tessellation when nodes/seed/iterations match, else a freshly
    generated SSNN) and write it; returns the path and the retina. An existing ``config.out``
    is refused (before the build) unless ``on_existing`` is ``force``."""
    guard_output(config.out, on_existing)
    require(config.width >= 8 and config.height >= 8,
            f"--width/--height must be >= 8, found {config.width}x{config.height}")
    fixation = None
    if config.fixation_x is not None or config.fixation_y is not None:
        require(config.fixation_x is not None and config.fixation_y is not None,
                "give both --fixation-x and --fixation-y (found one)")
        fixation = (config.fixation_x, config.fixation_y)
    if config.tessellation:
        points = load_tessellation(config.tessellation)
        source, seed = config.tessellation, None
    else:
        name = shipped_name(config.nodes, config.seed, config.iterations)
        if name is not None:
            points, source = load_tessellation(name), f"shipped:{name}"
        else:
            points = generate_ssnn(
                SSNNConfig(nodes=config.nodes, iterations=config.iterations, seed=config.seed),
                show_progress=show_progress,
            )
            source = f"ssnn:nodes={config.nodes},seed={config.seed},iterations={config.iterations}"
        seed = config.seed
    retina = Retina.build(points, (config.width, config.height), fixation,
                          rules=FieldRules(lens_width=config.lens_width),
                          cortical=CorticalRules(scale=config.scale), source=source, seed=seed)
    return retina.save(config.out, on_existing=on_existing), retina


@dataclass(frozen=True)
class RetinaImportConfig:
    """Options of ``retinakit retina import``."""

    #: A RetinaVision node table (.pkl, used as is) or tessellation (.mat, scaled by our rules).
    file: str
    #: Where the retina artifact is written.
    out: str
    #: Image size the retina samples.
    width: int = 1280
    height: int = 800
    #: Fixation (column, row) in px; None = RetinaVision's integer centre (W // 2, H // 2),
    #: where its ``Retina.sample`` places the table, so the import samples as RetinaVision does.
    fixation_x: float | None = None
    fixation_y: float | None = None
    #: Cortical image size factor stored with the retina (convert can override it).
    scale: float = 1.0
    #: Where each Gaussian is centred (retinakit.retina.interop.CENTRES): "subpixel", at the
    #: node's true position (a node table's ecc/angle columns), as RetinaVision's generator
    #: and its shipped coefficients place it; "rounded", at the table's x, y, which
    #: RetinaVision rounds to the kernel grid (the import before #58). A .mat tessellation's
    #: scaled points are exact; "rounded" rounds them the same way.
    centres: str = DEFAULT_CENTRES


def import_retina(config: RetinaImportConfig, *,
                  on_existing: OnExisting | str = OnExisting.REFUSE) -> tuple[Path, Retina]:
    """Build a retina from a RetinaVision file and write it (an existing ``config.out`` is
    refused unless ``on_existing`` is ``force``)."""
    from retinakit.retina.interop import import_retinavision

    guard_output(config.out, on_existing)
    require(config.width >= 8 and config.height >= 8,
            f"--width/--height must be >= 8, found {config.width}x{config.height}")
    if config.fixation_x is not None or config.fixation_y is not None:
        require(config.fixation_x is not None and config.fixation_y is not None,
                "give both --fixation-x and --fixation-y (found one)")
        fixation = (config.fixation_x, config.fixation_y)
    else:
        fixation = retinavision_fixation((config.width, config.height))
    check_centres(config.centres)
    path = Path(config.file)
    table = import_retinavision(path)
    retina = Retina.build(table, (config.width, config.height), fixation,
                          cortical=CorticalRules(scale=config.scale),
                          source=f"retinavision:{path.name}", centres=config.centres)
    return retina.save(config.out, on_existing=on_existing), retina
