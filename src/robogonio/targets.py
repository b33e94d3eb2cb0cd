"""The physical calibration targets: their geometry, shared by the calibration and the twin.

- ``Board``: the checkerboard, counted by its inner corners as OpenCV counts them;
- ``ARTIFACT_SPHERES``: the sphere artifact (the paper's Fig. 7);
- ``Mirror``: the front-surface mirror laid on the sample plane for the bulb calibration;
- ``Kind`` and ``KIND_SPECS``: what stands in the sample's place in a session (a sample,
  the reference, or one of the targets), and how each kind is lit, exposed and rendered.

Lengths in mm. The artifact's and the mirror's frames coincide with the sample frame (both
lie on the sample plane, centred), the board's has its origin at the board centre.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from robogonio.errors import ParameterError

__all__ = [
    "ARTIFACT_SPHERES",
    "KINDS",
    "KIND_SPECS",
    "SCAN_KINDS",
    "Board",
    "CharucoBoard",
    "Kind",
    "KindSpec",
    "Mirror",
    "board_from_spec",
    "kind_spec",
]


class Kind(StrEnum):
    """What stands in the sample's place during an acquisition: the kinds of session."""

    MATERIAL = "material"
    SPECTRALON = "spectralon"
    CHECKERBOARD = "checkerboard"
    ARTIFACT = "artifact"
    MIRROR = "mirror"
    LIGHT_TRAP = "light_trap"


@dataclass(frozen=True)
class KindSpec:
    """How a session of one kind is taken and rendered.

    ``lights``: ``"schedule"`` (the plan's (stop, bulb) pairs, in the plan's order, so that
    the material and the reference pair up), ``"top"`` (every stop once, under the arch's
    highest bulb) or ``"mirror"`` (each bulb from the stops where its reflection is in
    view) or ``"trap"`` (a few stops of the schedule with their bulbs:
    ``robogonio.plan.trap.design_trap_views``). ``scan``: measured through the sample's
    region of interest and exposed for it (a BRDF scan); otherwise a calibration target
    exposed for the whole image.
    ``on_stand``: a surface of its own on the sample stand, at its own height (the sample,
    the reference panel); the targets lie on the sample plane. ``calibration_poses``: may
    be taken along seeded calibration poses instead of the plan's hemisphere.
    ``dark_expected``: a frame with no lit bulb in it is expected (a bulb's reflection may
    fall just out of view), not a dead bulb. ``edges``: edges carry the measurement
    (corners, sphere contours, a bulb's image), so the twin renders it antialiased.
    ``peak_exposure``: what is measured is a few bright pixels in a dark image (a bulb's
    image in the mirror), so the exposure puts the image's brightest pixel in range and asks
    nothing of the image's mean.
    """

    doc: str
    lights: str
    scan: bool = False
    on_stand: bool = False
    calibration_poses: bool = False
    dark_expected: bool = False
    edges: bool = False
    peak_exposure: bool = False


#: Each kind's spec (``kind_spec``).
KIND_SPECS: dict[Kind, KindSpec] = {
    Kind.MATERIAL: KindSpec("the sample", "schedule", scan=True, on_stand=True),
    Kind.SPECTRALON: KindSpec("the reference panel", "schedule", scan=True, on_stand=True),
    Kind.CHECKERBOARD: KindSpec("the checkerboard", "top", calibration_poses=True, edges=True),
    Kind.ARTIFACT: KindSpec("the sphere artifact", "top", calibration_poses=True, edges=True),
    Kind.MIRROR: KindSpec(
        "the mirror", "mirror", dark_expected=True, edges=True, peak_exposure=True
    ),
    Kind.LIGHT_TRAP: KindSpec(
        "a light trap (the cell's stray light alone)", "trap", scan=True, on_stand=True
    ),
}

#: The kinds' names, in order.
KINDS = tuple(k.value for k in Kind)
#: The kinds measured through the sample's region of interest (the BRDF scans).
SCAN_KINDS = tuple(k.value for k, spec in KIND_SPECS.items() if spec.scan)


def kind_spec(kind) -> KindSpec:
    """The spec of a session kind (a ``Kind`` or its name), or a ValueError naming them."""
    try:
        return KIND_SPECS[Kind(kind)]
    except ValueError:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}") from None


#: The sphere artifact: (x_mm, y_mm, height of the centre above the base plate mm,
#: radius_mm) in the artifact frame, which coincides with the sample frame (the sample
#: surface is aligned with the base plate). Spheres at different heights and radii make the
#: pose well conditioned from every direction of the hemisphere.
ARTIFACT_SPHERES = np.array(
    [
        [0.0, 0.0, 15.0, 15.0],
        [40.0, 10.0, 35.0, 10.0],
        [-30.0, 35.0, 22.0, 12.5],
        [-20.0, -40.0, 10.0, 10.0],
        [35.0, -35.0, 45.0, 8.0],
    ]
)
ARTIFACT_SPHERES.setflags(write=False)


#: The ArUco dictionary of a ChArUco board unless the rig names another.
ARUCO_DICTIONARY = "DICT_5X5_100"

#: The radius of the sample's region of interest, mm: the disc about the sample centre that
#: each frame is reduced over (and read through its window).
ROI_RADIUS_MM = 15.0


@dataclass(frozen=True)
class Board:
    """A checkerboard target: inner corners ``cols x rows``, squares of ``square_mm``.

    The target frame has its origin at the board centre, x along the columns, y
    along the rows, z out of the board's face. The printed board has one square more
    than inner corners each way.
    """

    cols: int = 13
    rows: int = 10
    square_mm: float = 11.0
    #: Every corner is seen in a view, in OpenCV's order (a partial view finds no board):
    #: what the reprojection refinement and the predicted corner order need.
    full_view = True

    def __post_init__(self):
        if int(self.cols) < 3 or int(self.rows) < 3:
            raise ValueError(
                f"a board needs 3 x 3 inner corners or more, got {self.cols} x {self.rows}"
            )
        if not (np.isfinite(self.square_mm) and self.square_mm > 0):
            raise ValueError(f"the board's square must be a positive size, got {self.square_mm} mm")

    @classmethod
    def from_spec(cls, spec: str, square_mm: float) -> Board:
        """A board from ``"COLSxROWS"`` (inner corners, as OpenCV counts them) and its square."""
        try:
            cols, rows = (int(v) for v in str(spec).lower().split("x"))
        except ValueError:
            raise ParameterError(
                f"a board is COLSxROWS inner corners (24x17), got {spec!r}", "board"
            ) from None
        return cls(cols, rows, float(square_mm))

    @property
    def points(self) -> np.ndarray:
        """Inner corners in the target frame, (cols * rows, 3), mm, row-major as OpenCV."""
        j, i = np.mgrid[0 : self.rows, 0 : self.cols]
        x = (i.ravel() - (self.cols - 1) / 2) * self.square_mm
        y = (j.ravel() - (self.rows - 1) / 2) * self.square_mm
        return np.column_stack([x, y, np.zeros_like(x)])


@dataclass(frozen=True)
class CharucoBoard:
    """A ChArUco target: ``cols x rows`` squares (as OpenCV's ``CharucoBoard`` counts them) of
    ``square_mm``, ArUco markers of ``marker_mm`` from ``dictionary`` in the white squares.

    Its corners are the inner chessboard corners, ``(cols - 1) * (rows - 1)`` of them,
    identified by the markers: a partly visible board still gives corners. The target frame
    is OpenCV's (origin at the board's corner, x along the columns, y along the rows).
    """

    cols: int
    rows: int
    square_mm: float
    marker_mm: float
    dictionary: str = ARUCO_DICTIONARY
    #: A view shows the corners it sees, identified by the markers (``(ids, uv)``).
    full_view = False

    def __post_init__(self):
        if int(self.cols) < 3 or int(self.rows) < 3:
            raise ValueError(
                f"a ChArUco board needs 3 x 3 squares or more, got {self.cols} x {self.rows}"
            )
        if not 0 < self.marker_mm < self.square_mm:
            raise ValueError(
                f"the markers ({self.marker_mm} mm) must be smaller than the squares "
                f"({self.square_mm} mm)"
            )

    @property
    def points(self) -> np.ndarray:
        """The inner corners, ``((cols - 1) * (rows - 1), 3)`` mm, in OpenCV's id order."""
        j, i = np.mgrid[0 : self.rows - 1, 0 : self.cols - 1]
        x, y = (i.ravel() + 1) * self.square_mm, (j.ravel() + 1) * self.square_mm
        return np.column_stack([x, y, np.zeros_like(x)]).astype(float)

    def opencv(self):
        """The board as OpenCV's ``cv2.aruco.CharucoBoard``."""
        import cv2

        name = getattr(cv2.aruco, self.dictionary, None)
        if not isinstance(name, int) or not self.dictionary.startswith("DICT_"):
            raise ValueError(f"unknown ArUco dictionary {self.dictionary!r} (e.g. DICT_5X5_100)")
        d = cv2.aruco.getPredefinedDictionary(name)
        return cv2.aruco.CharucoBoard((self.cols, self.rows), self.square_mm, self.marker_mm, d)


def board_from_spec(spec: str, square_mm: float, marker_mm=None, dictionary=ARUCO_DICTIONARY):
    """A checkerboard from ``"COLSxROWS"`` (inner corners), or a ChArUco board from
    ``"charuco:COLSxROWS"`` (squares, with ``marker_mm`` and ``dictionary``).
    """
    text = str(spec)
    if text.lower().startswith("charuco:"):
        if marker_mm is None:
            raise ParameterError("a ChArUco board needs the size of its markers", "marker_mm")
        cols, rows = _dims(text[8:])
        return CharucoBoard(cols, rows, float(square_mm), float(marker_mm), dictionary)
    return Board.from_spec(text, square_mm)


def _dims(text: str) -> tuple[int, int]:
    try:
        cols, rows = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ParameterError(f"a board is COLSxROWS (24x17), got {text!r}", "board") from None
    return cols, rows


@dataclass(frozen=True)
class Mirror:
    """The square front-surface mirror on the sample plane, centred, of side ``size_mm``."""

    size_mm: float = 300.0

    @property
    def half_mm(self) -> float:
        """Half the mirror's side, mm."""
        return self.size_mm / 2
