"""Datasets for other tools, made from a retinakit ``images`` or ``cortical`` artifact.

- :mod:`.lerobot`: a LeRobot dataset folder, format v3.0 (``meta/info.json``, parquet frames, one
  H.264 mp4 per camera), written with pyarrow and imageio-ffmpeg to LeRobot's documented layout;
  ``make lerobot-check`` loads one with LeRobot's own reader in a separate environment.
- :mod:`.minari_format`: a Minari dataset, written and read through ``minari`` (the
  ``[minari]`` extra).

Both take the episodes as collected: observations are the frames (and the arm's state), actions
the moves between them, rewards the env's (since images schema 2, :mod:`retinakit.data.collect`).
``retinakit export-dataset`` is the command; :func:`export_dataset` the library call.
"""

from retinakit.dataset_formats.export import FORMATS, DatasetExportConfig, export_dataset

__all__ = ["FORMATS", "DatasetExportConfig", "export_dataset"]
