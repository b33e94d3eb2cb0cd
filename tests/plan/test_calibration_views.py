"""Calibration views that see their whole board: the view test against hand-built cameras,
and the planned views against the twin's own images.
"""

import numpy as np
import pytest

from robogonio.calib.intrinsics import detect_corners
from robogonio.plan import make_plan
from robogonio.plan.calibration import (
    VIEW_MARGIN,
    board_in_view,
    calibration_plan,
    calibration_stops,
    sees_board,
)
from robogonio.rig.sim.twin import TwinParams, make_twin
from robogonio.targets import Board

#: The twin's image scale here (270 x 216 px): enough for the detector to find a 13 x 10 board.
SCALE = 0.08


def _straight_down(distance_mm, quarter_turn=False):
    """A camera above the sample origin looking straight down, built by hand: image x along
    the sample's +x and image y along its -y (or, turned a quarter about the axis, image x
    along -y and image y along -x).
    """
    T = np.eye(4)
    x, y = ([0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]) if quarter_turn else ([1, 0, 0], [0, -1, 0])
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, [0, 0, -1], [0, 0, distance_mm]
    return T


def test_a_view_sees_the_board_where_its_outline_fits_the_image(cfg):
    """The outline (corners' grid and half a square around it) against the pinhole's image
    at the distance where it just fits, across and along the image's long side.
    """
    cam, board = cfg.camera, Board()
    f = cam.fx_px
    m = VIEW_MARGIN * min(cam.width_px, cam.height_px)
    half_w = board.cols * board.square_mm / 2  # the corners' grid and half a square: x
    half_h = board.rows * board.square_mm / 2
    # Unturned: the board's x along the image's width, its y along the height.
    fit = max(f * half_w / ((cam.width_px - 1) / 2 - m), f * half_h / ((cam.height_px - 1) / 2 - m))
    assert sees_board(cam, _straight_down(fit * 1.01), board)
    assert not sees_board(cam, _straight_down(fit * 0.99), board)
    # A quarter turn puts the board's long side along the image's short one: farther.
    turned = max(
        f * half_w / ((cam.height_px - 1) / 2 - m), f * half_h / ((cam.width_px - 1) / 2 - m)
    )
    assert turned > fit * 1.05
    assert not sees_board(cam, _straight_down(turned * 0.99, quarter_turn=True), board)
    assert sees_board(cam, _straight_down(turned * 1.01, quarter_turn=True), board)
    # A camera facing away sees nothing; the shapes broadcast.
    away = _straight_down(400.0)
    away[:3, 2] *= -1
    away[:3, 0] *= -1
    both = np.stack([_straight_down(400.0), away])
    np.testing.assert_array_equal(sees_board(cam, both, board), [True, False])


def _images(cfg, plan, seed=3):
    tw = make_twin(cfg, "checkerboard", seed=seed, params=TwinParams(scale=SCALE))
    tw.lights.on(cfg.lights.count - 1)
    tw.camera.set_exposure(0.05)
    for q in plan.ik.joints:
        tw.robot.move_to_joints(q)
        yield tw.camera.capture().image, tw.camera.black_level_dn


def test_planned_views_find_the_board_in_the_twins_images(cfg):
    """Every view of a calibration plan finds the board in the twin's own rendering; of
    views drawn without the test, those it says miss the board find none.
    """
    board = cfg.board.board
    plan = calibration_plan(cfg, 8, seed=0)
    assert len(plan.stops) == 8 and board_in_view(plan, board).all()
    d = np.linalg.norm(plan.stops.cam2sample[:, :3, 3], axis=1)
    assert np.ptp(d) > 80, "near and far views both"
    for img, black in _images(cfg, plan):
        assert detect_corners(img, board, black_level_dn=black) is not None
    loose = make_plan(cfg, stops=calibration_stops(cfg, 6, seed=0))
    found = np.array(
        [detect_corners(img, board, black_level_dn=k) is not None for img, k in _images(cfg, loose)]
    )
    # The outline past the image by 3 % of its short side: no board found; inside it by
    # 1 %: found. (The twin finds it down to about -1 %.)
    miss, fits = ~board_in_view(loose, board, -0.03), board_in_view(loose, board, 0.01)
    assert miss.sum() >= 2 and fits.sum() >= 4, "the drawn views should be of both kinds"
    assert not found[miss].any() and found[fits].all()


def test_a_plan_of_more_views_than_can_see_the_board_is_refused(cfg):
    with pytest.raises(ValueError, match="see all of the board's corners"):
        calibration_plan(cfg, 20, board=Board(40, 30, 11.0))
