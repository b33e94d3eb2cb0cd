"""File formats as read/write pairs, with one atomic-write helper (``robogonio.io.atomic``).

- MERL binary cubes: ``read_merl``, ``write_merl`` (``robogonio.io.merl``);
- samples tables (CSV): ``read_samples``, ``write_samples`` (``robogonio.io.samples``);
- the plan folder: ``write_plan``, ``read_plan`` (``robogonio.io.plan``);
- the calibration files and the combined calibration (``robogonio.io.calibration``), the
  twin's truth (``robogonio.io.truth``), the PCA prior's folder and cache
  (``robogonio.io.prior``), robot pose files (``robogonio.io.poses``), materials by
  name or file (``robogonio.io.materials``) and a demo's summary as typed records
  (``robogonio.io.summary``): each its own module.
"""

from robogonio.io.merl import check_merl_channels, read_merl, write_merl
from robogonio.io.samples import read_samples, write_samples

__all__ = ["check_merl_channels", "read_merl", "read_samples", "write_merl", "write_samples"]
