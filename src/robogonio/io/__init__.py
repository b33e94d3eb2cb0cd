"""File formats as read/write pairs, with one atomic-write helper (``robogonio.io.atomic``).

- MERL binary cubes: ``read_merl``, ``write_merl`` (``robogonio.io.merl``);
- samples tables (CSV): ``read_samples``, ``write_samples`` (``robogonio.io.samples``);
- the plan folder: ``write_plan``, ``read_plan`` (``robogonio.io.plan``).

Formats still written beside their stage (the calibration JSON, the twin's truth, the PCA
prior) come here in the structural step in progress.
"""

from robogonio.io.merl import read_merl, write_merl
from robogonio.io.samples import read_samples, write_samples

__all__ = ["read_merl", "read_samples", "write_merl", "write_samples"]
