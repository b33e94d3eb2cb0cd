"""Run a capture schedule on a rig and journal every capture.

The runner moves the robot only to the joints of a checked plan, switches the
bulbs, controls the exposure per capture (with dark frames per exposure), and
writes each capture durably before journaling it. Faults (a device timeout, a
dropped frame, a bulb that does not light) are retried with exponential
backoff; when the retries run out the scan stops with an ``AcquisitionError``
that says what failed, and the journal holds every capture completed before.

A capture's frames depend only on the capture itself and on what the journal holds of
the captures before it (the exposure search starts from a prediction made of the latest
journaled capture of the same bulb), so a resumed scan ends with the same captures as
one that was never interrupted.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from bisect import insort as bisect_insort
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robogonio.acquire.clock import SoftwareClock
from robogonio.acquire.exposure import ExposurePolicy, roi_stats, snap
from robogonio.acquire.session import (
    CaptureRecord,
    Session,
    SessionMismatch,
    exposure_key,
    read_image,
    write_image_atomic,
)
from robogonio.camera import CameraModel, roi_mask
from robogonio.frames import invert_transform
from robogonio.io.checksum import file_matches
from robogonio.io.truth import append_capture_truth
from robogonio.plan.mirror import design_mirror_views, mirror_views
from robogonio.plan.planner import check_visits, visits_of
from robogonio.plan.trap import design_trap_views
from robogonio.progress import progress_shown
from robogonio.rig.protocols import HardwareFault
from robogonio.sensor import SensorModel, brighter_than_dark
from robogonio.targets import ROI_RADIUS_MM, Kind, kind_spec

__all__ = [
    "AcquisitionError",
    "RetryPolicy",
    "Runner",
    "brighter_than_dark",
    "capture_mask",
    "kind_schedule",
    "mirror_views",
]


class AcquisitionError(RuntimeError):
    """The scan stopped: retries of a fault ran out. The journal is consistent."""


@dataclass(frozen=True)
class RetryPolicy:
    """How often a device fault is retried, and the waits between the tries (doubled each)."""

    retries: int = 3
    backoff_s: float = 0.5  # doubled after every failed attempt

    def delays(self):
        """The waits before each retry, s."""
        return [self.backoff_s * 2**k for k in range(self.retries)]


def kind_schedule(plan, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Stops and lights (m,) of the captures of one acquisition kind.

    As the kind's ``KindSpec.lights`` says: ``schedule`` (material, spectralon): the
    plan's schedule (same pairs, same order, so the two scans pair up); ``top``
    (checkerboard, artifact): every stop once, lit by the arch's highest bulb; ``mirror``:
    the views designed for the bulbs' positions among those where a reflection is in view
    (``robogonio.plan.mirror.design_mirror_views``); ``trap``: a few stops of the
    schedule with their bulbs (``robogonio.plan.trap.design_trap_views``).
    """
    lights = kind_spec(kind).lights
    if lights == "schedule":
        if not len(plan.schedule.stop):
            raise ValueError(
                "the plan has no (stop, light) pair to capture: every pair is excluded "
                "(see plan.json's pairs_left_out and [schedule] in rig.toml)"
            )
        return plan.schedule.stop.copy(), plan.schedule.light.copy()
    n = len(plan.stops)
    if lights == "top":
        return np.arange(n), np.full(n, plan.config.lights.top_bulb)
    if lights == "mirror":
        return design_mirror_views(plan)
    if lights == "trap":
        return design_trap_views(plan)
    raise ValueError(f"{kind!r} sessions are lit by {lights!r}, which no schedule knows")


#: The longest side of a material or Spectralon scan's preview, pixels (a frame is
#: subsampled to it). A calibration target's preview keeps the frame's size: an operator
#: reads the artifact's sphere centres off it in the frame's pixels.
PREVIEW_PX = 640


def write_preview(path: Path, image, black_level_dn: float, max_px: int | None = None) -> None:
    """A frame as a PNG to look at while a scan runs: every k-th pixel so that its longer
    side is at most ``max_px`` (None: every pixel), black removed, scaled to its 99.5th
    percentile, gamma 2.2 (a colour frame as it is, another's planes as their mean).
    """
    import cv2

    k = max(1, -(-max(image.shape[:2]) // max_px)) if max_px else 1
    img = image[::k, ::k].astype(np.float32) - np.float32(black_level_dn)
    img = img[..., ::-1] if img.shape[-1] == 3 else img.mean(axis=-1)  # OpenCV: B, G, R
    top = max(float(np.percentile(img, 99.5)), 1.0)
    png = (np.clip(img / top, 0, 1) ** (1 / 2.2) * 255).astype(np.uint8)
    if not cv2.imwrite(str(path), png):
        raise OSError(f"{path} could not be written")


def capture_mask(cfg, kind, shape, flange2base, radius_mm: float = ROI_RADIUS_MM) -> np.ndarray:
    """The pixels (h, w) whose exposure a capture of ``kind`` controls, and whose mean its
    frames record: the sample's region of interest seen through the nominal camera from the
    reported flange pose; for targets measured by their edges (board, spheres, bulbs), which
    must not saturate anywhere in view, the whole image.
    """
    if not kind_spec(kind).scan:
        return np.ones(shape[:2], bool)
    camera = CameraModel.nominal(cfg.camera, shape[:2])
    cam2sample = invert_transform(cfg.hemisphere.sample2base) @ camera.cam2base(flange2base)
    return roi_mask(camera, shape[:2], cam2sample, radius_mm)


def _region(mask):
    """A frame's region of interest as the window that holds it and its pixels there: the
    statistics between captures read the window only (a few per cent of a real frame).
    """
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if not len(rows):
        return (slice(0, 0), slice(0, 0)), mask[:0, :0]
    window = (slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1))
    return window, mask[window]


@dataclass
class _Shot:
    """The frames of one capture, their exposures and region-of-interest means."""

    frames: list = field(default_factory=list)
    exposures: list = field(default_factory=list)
    means: list = field(default_factory=list)
    attempts: int = 0
    trials: list = field(default_factory=list)  # exposures of frames taken and not kept

    def add(self, frame, exposure_s: float, stats) -> None:
        self.frames.append(frame)
        self.exposures.append(exposure_s)
        self.means.append(stats.mean.tolist())


@dataclass
class Runner:
    """Acquire one session.

    Parameters
    ----------
    session : Session
    plan : robogonio.plan.Plan
        A checked plan; its joints are the only motion targets.
    robot, camera, lights :
        Devices implementing the rig Protocols.
    kind : str
        What is in the sample's place (see ``kind_schedule``). Material and
        Spectralon scans expose for the sample's region of interest; the
        calibration targets for the whole image.
    truth : callable, optional
        ``truth(capture) -> dict`` written to ``truth/captures.jsonl`` before each
        capture is journaled (the twin's true poses; None on a real rig).
    sensor : SensorModel, optional
        The camera's sensor (the session's); by default the camera's black level and
        saturation with a nominal noise model.
    """

    session: Session
    plan: object
    robot: object
    camera: object
    lights: object
    kind: str = "material"
    exposure: ExposurePolicy = field(default_factory=ExposurePolicy)
    retry: RetryPolicy = field(default_factory=RetryPolicy)
    roi_radius_mm: float = ROI_RADIUS_MM
    truth: object = None
    progress: bool = True
    previews: int = 24
    sleep: object = time.sleep
    sensor: SensorModel | None = None

    def __post_init__(self):
        if self.kind == Kind.LIGHT_TRAP:  # a faint signal, needed to a few tenths of a %
            self.exposure = self.exposure.for_light_trap()
        # The software's own time between frames: the devices' calls and the waits apart.
        self._clock = SoftwareClock()
        self._previews = []  # the previews being written (``_preview``)
        self.robot, self.lights = self._clock.timed(self.robot), self._clock.timed(self.lights)
        self.camera = self._clock.timed(self.camera)
        self._truth_log = None
        if self.truth is not None:  # the twin's truth: none of a real scan's time
            truth, root = self.truth, self.session.root
            self._truth_log = self._clock.apart(
                lambda c: append_capture_truth(root, {"capture": c, **truth(c)})
            )
        sleep = self.sleep
        self.sleep = lambda seconds: self._clock.wait(sleep, seconds)
        if self.sensor is None:
            bits = round(float(np.log2(float(self.camera.saturation) + 1)))
            self.sensor = SensorModel(bits=bits, black_level_dn=float(self.camera.black_level_dn))
        if not getattr(self.plan, "checked", False):
            raise ValueError("refusing to drive the robot from a plan that was not checked")
        self.stops, self.lights_of = kind_schedule(self.plan, self.kind)
        # A calibration kind visits the stops in its own order: check those moves too.
        check_visits(self.plan, visits_of(self.stops))
        self._at_stop = None
        self._darks = {}
        self._by_light = {}  # bulb -> [(capture, exposure, ROI means)] journaled, sorted
        self._peak_exposures = []  # [(capture, exposure)] journaled, sorted (a mirror's)
        # Which session a frame belongs to, in its metadata: a frame copied from another
        # kind of scan or plan is told by repair and check (robogonio.acquire.repair).
        self._marks = {"kind": str(self.kind), "plan_digest": self.plan.digest()}

    # Device calls with retries --------------------------------------------------

    def _retrying(self, what: str, fn):
        delays = self.retry.delays()
        for attempt in range(len(delays) + 1):
            try:
                return fn(), attempt
            except HardwareFault as exc:
                self.session.log("warning", f"{what}: {exc} (attempt {attempt + 1})")
                if attempt == len(delays):
                    raise AcquisitionError(
                        f"{what} failed {attempt + 1} times, last: {exc}. The journal holds "
                        "every capture before it; fix the cause and resume with --resume"
                    ) from exc
                self.sleep(delays[attempt])
        raise AssertionError("unreachable")

    def _move(self, stop: int) -> int:
        if self._at_stop == stop:
            return 0
        q = self.plan.ik.joints[stop]
        _, attempts = self._retrying(f"move to stop {stop}", lambda: self.robot.move_to_joints(q))
        self._at_stop = stop
        return attempts

    def _frame(self, what: str, exposure_s: float, light=None, ahead=None):
        """One frame, retried on faults. ``light``: the bulb it needs lit (lit again first
        when a try before switched ahead); ``ahead()``: run once the exposure has ended,
        while the frame reads out.
        """
        self.camera.set_exposure(exposure_s)

        def take():
            if light is not None and self.lights.state() != light:
                self.lights.on(light)
            self._clock.trigger()
            self.camera.trigger()
            if ahead is not None:
                ahead()
            frame = self.camera.fetch()
            self._clock.arrival()
            return frame

        return self._retrying(what, take)

    def _ahead(self, c: int):
        """What to do while capture ``c``'s first frame reads out: switch on the next
        capture's bulb when it is at the same stop (``[capture] switch_during_readout``, a
        triggered camera). Should the frame call for another, its own bulb is lit again.
        """
        if not self.plan.config.capture.switch_during_readout:
            return None
        if not getattr(self.camera, "triggered", False):
            return None
        n = c + 1
        if n >= len(self.stops) or self.stops[n] != self.stops[c]:
            return None
        nxt = int(self.lights_of[n])
        if nxt == int(self.lights_of[c]):
            return None
        return lambda: self.lights.on(nxt)

    def _dark(self, exposure_s: float) -> np.ndarray:
        """The dark frame of an exposure (taken once per session, all bulbs off)."""
        key = exposure_key(exposure_s)
        if key in self._darks:
            return self._darks[key]
        known = self.session.dark_files()
        if key in known:
            img = read_image(known.path(None, exposure_s))
        else:
            lit = self.lights.state()  # this capture's bulb, or the next one's already
            self.lights.all_off()
            frame, _ = self._frame(f"dark frame {exposure_s:.4g} s", exposure_s)
            rel = f"darks/dark_{exposure_s:.6e}.tiff"
            self.session.set_aside(rel, "a dark frame the journal does not know")
            meta = {"dark": True, "exposure_s": float(exposure_s)}
            sha = write_image_atomic(self.session.root / rel, frame.image, meta)
            self.session.commit_dark(exposure_s, rel, sha)
            if lit is not None:
                self.lights.on(lit)
            img = frame.image
        self._darks[key] = img
        return img

    # One capture ---------------------------------------------------------------------

    def _capture(self, c: int):
        stop, light = int(self.stops[c]), int(self.lights_of[c])
        t0 = time.time()
        attempts = self._move(stop)
        if self.lights.state() != light:  # switched on while the capture before read out
            self.lights.on(light)
        pose = np.asarray(self.robot.flange_pose())
        key = pose.tobytes()  # every bulb of a stop: one pose, one region
        if getattr(self, "_region_key", None) != key:
            cfg, shape = self.plan.config, self.camera.shape
            mask = capture_mask(cfg, self.kind, shape, pose, self.roi_radius_mm)
            self._region_key, self._region = key, _region(mask)
        shot = self._expose(c, stop, light, self._region)
        shot.attempts += attempts
        self._store(c, stop, light, pose, t0, shot)
        return shot.frames, shot.exposures

    def _bracket(self, c: int, region) -> _Shot:
        """The frames of one capture: an exposure that keeps the region of interest in
        range, then longer ones for channels under the noise floor, and a Spectralon scan's
        linearity frame (``ExposurePolicy.linearity``).
        """
        sensor, full = self.sensor, self.sensor.full_range_dn
        peak = kind_spec(self.kind).peak_exposure  # a bulb's image: its brightest pixels
        shot = _Shot()
        window, inside = region
        e = self._start_exposure(c, int(inside.sum()))
        light = int(self.lights_of[c])
        for trial in range(self.exposure.max_trials):
            ahead = self._ahead(c) if trial == 0 else None
            frame, a = self._frame(f"capture {c}", e, light, ahead)
            shot.attempts += a
            st = roi_stats(frame.image[window], inside, sensor, high=not peak)
            if peak:
                clip = sensor.clip_dn - sensor.black_level_dn
                noise = sensor.read_noise_dn
                ok, nxt = self.exposure.next_peak_exposure(e, st, clip, full, noise)
            else:
                ok, nxt = self.exposure.next_exposure(e, st, full)
            if ok or trial == self.exposure.max_trials - 1:
                break  # the last trial is kept as it is (labelled with its own exposure)
            shot.trials.append(e)
            e = nxt
        shot.add(frame, e, st)
        first = st
        while not peak and len(shot.frames) < self.exposure.max_bracket:
            longer = self.exposure.bracket(shot.exposures[-1], st)
            if longer is None:
                break
            frame, a = self._frame(f"capture {c} bracket", longer, light)
            shot.attempts += a
            st = roi_stats(frame.image[window], inside, sensor, high=not peak)
            shot.add(frame, longer, st)
        longer = None
        if self.kind == Kind.SPECTRALON:
            longer = self.exposure.linearity(c, len(self.stops), shot.exposures[0], first, full)
        if longer is not None:  # the response's departure from linear: one radiance, two levels
            frame, a = self._frame(f"capture {c} linearity", longer, light)
            shot.attempts += a
            shot.add(frame, longer, roi_stats(frame.image[window], inside, sensor, high=False))
        return shot

    def _start_exposure(self, c: int, pixels: int) -> float:
        """The exposure capture ``c`` starts from: predicted from the latest journaled
        capture of the same bulb before it (``ExposurePolicy.predict``; a light trap's, of
        any bulb, where its bulb has none), else the fixed guess; a bulb's image in the
        mirror (``peak_exposure``), the latest journaled capture's exposure, else the
        shortest (the camera sees the bulb itself, the brightest thing in its view: from the
        fixed guess the first capture took five trials, each shortened by 4). Journaled
        values only, so a resumed scan takes the frames an uninterrupted one would.
        """
        import bisect

        if kind_spec(self.kind).peak_exposure:  # the latest journaled capture's, any bulb
            k = bisect.bisect_left(self._peak_exposures, (c,))
            return self._peak_exposures[k - 1][1] if k else snap(self.exposure.min_s)
        earlier = self._by_light.get(int(self.lights_of[c]), [])
        k = bisect.bisect_left(earlier, (c,))
        if k == 0 and self.kind == Kind.LIGHT_TRAP:  # stray light is alike under every bulb
            before = [r for rows in self._by_light.values() for r in rows if r[0] < c]
            if before:
                _, e, mean = max(before)
                return self.exposure.predict(e, mean, self.sensor, pixels)
        if k == 0:
            return snap(self.exposure.start_s)
        _, e, mean = earlier[k - 1]
        return self.exposure.predict(e, mean, self.sensor, pixels)

    def _journaled(self, rec) -> None:
        """Keep a journaled capture's first exposure and ROI means for the predictions."""
        if kind_spec(self.kind).peak_exposure:
            bisect_insort(self._peak_exposures, (int(rec.capture), float(rec.exposures_s[0])))
            return
        if not kind_spec(self.kind).scan:
            return  # calibration targets expose for the whole image: no prediction
        lst = self._by_light.setdefault(int(rec.light), [])
        item = (int(rec.capture), float(rec.exposures_s[0]), list(rec.roi_mean_dn[0]))
        bisect_insort(lst, item)

    def _expose(self, c: int, stop: int, light: int, region) -> _Shot:
        """The frames of one capture, taken again (with a pause) while the bulb does not
        light; every kept exposure gets its dark frame.
        """
        attempts = 0
        for bulb_try in range(self.retry.retries + 1):
            shot = self._bracket(c, region)
            attempts += shot.attempts
            # In the mirror the lit bulb is a few pixels, and its reflection may fall just out
            # of view: a dark image there does not tell a dead bulb (the calibration rejects
            # the view instead).
            if kind_spec(self.kind).dark_expected or self._bulb_lit(
                shot.frames[-1], shot.exposures[-1]
            ):
                for e_k in shot.exposures:  # every kept exposure needs its dark frame
                    self._dark(e_k)
                shot.attempts = attempts
                return shot
            self.session.log(
                "warning", f"capture {c}: bulb {light} did not light (attempt {bulb_try + 1})"
            )
            if bulb_try == self.retry.retries:
                raise AcquisitionError(
                    f"bulb {light} does not light (capture {c}, stop {stop}): the image equals "
                    f"the dark frame after {bulb_try + 1} attempts. Check the bulb and its relay,"
                    " then resume with --resume"
                )
            self.lights.all_off()
            self.sleep(self.retry.delays()[bulb_try])
            self.lights.on(light)
        raise AssertionError("unreachable")

    def _store(self, c: int, stop: int, light: int, pose, t0: float, shot: _Shot) -> None:
        """Write the frames durably (each with what the journal records in its metadata,
        nothing written over), then journal the capture.

        The frames are written on a thread while the next capture is taken, and the capture
        is journaled once they are durable (``_finish_pending``, at the next capture's store,
        at the scan's end, or when it stops): a stop in between loses at most the capture
        being written, which a resumed scan takes again.
        """
        self._finish_pending()
        joints = np.asarray(self.robot.joints())
        names = [f"images/c{c:05d}_e{k}.tiff" for k in range(len(shot.frames))]
        metas = []
        for k, rel in enumerate(names):
            self.session.set_aside(rel, f"capture {c} is taken again")
            # What the journal records of the capture (times and retries aside, so that the
            # same capture gives the same file), for rebuilding a lost journal.
            metas.append({
                "capture": c,
                "stop": stop,
                "light": light,
                "exposure_s": shot.exposures[k],
                "flange2base": pose.tolist(),
                "joints": joints.tolist(),
                "roi_mean_dn": shot.means[k],
                "exposures_s": list(shot.exposures),
                **self._marks,
            })  # fmt: skip
        if self._truth_log is not None:
            self._truth_log(c)
        software_s, waits_s = self._clock.take()
        rec = CaptureRecord(
            capture=c,
            stop=stop,
            light=light,
            exposures_s=shot.exposures,
            images=names,
            checksums=[],
            flange2base=pose,
            joints=joints,
            roi_mean_dn=shot.means,
            attempts=shot.attempts,
            t_start=t0,
            t_end=time.time(),
            trial_exposures_s=tuple(shot.trials),
            software_s=software_s,
            waits_s=waits_s,
        )
        root, images = self.session.root, [fr.image for fr in shot.frames]

        def write():
            return [write_image_atomic(root / rel, im, m)
                    for rel, im, m in zip(names, images, metas, strict=True)]  # fmt: skip

        self._pending = (rec, self._writer().submit(write))
        # The predictions read the capture now, as a resumed scan reads it from the journal.
        self._journaled(rec)

    def _writer(self):
        """The thread that writes the frames (one at a time, in capture order)."""
        from concurrent.futures import ThreadPoolExecutor

        if getattr(self, "_pool", None) is None:
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="frames")
        return self._pool

    def _finish_pending(self) -> None:
        """Journal the capture whose frames were being written, once they are durable."""
        pending, self._pending = getattr(self, "_pending", None), None
        if pending is not None:
            rec, future = pending
            self.session.commit_capture(dataclasses.replace(rec, checksums=future.result()))

    def _close_writer(self) -> None:
        """At the scan's end or stop: journal what was being written (if it was written),
        then end the writing thread.
        """
        try:
            self._finish_pending()
        except Exception as exc:  # the scan stops anyway; the capture is taken again
            self.session.log("warning", f"the last capture's frames were not written: {exc}")
        finally:
            if getattr(self, "_pool", None) is not None:
                self._pool.shutdown(wait=True)
                self._pool = None

    def _verify_darks(self, done) -> None:
        """Check every journaled dark frame against its checksum, and take again (lights off)
        those missing or damaged that a capture already done needs.
        """
        needed = {
            exposure_key(e)
            for r in self.session.captures()
            if r.capture in done
            for e in r.exposures_s
        }
        for e, (rel, sha) in self.session.darks().items():
            path = self.session.root / rel
            if not file_matches(path, sha):
                self.session.set_aside(rel, "the dark frame failed its checksum")
                self.session.forget_dark(e)
        have = {exposure_key(e) for e in self.session.darks()}
        for e in sorted(needed - have):
            self.session.log("warning", f"dark frame of {e:.6g} s missing: taken again")
            self._dark(e)

    def _bulb_lit(self, frame, exposure_s: float) -> bool:
        drift = self.plan.config.uncertainty.black_level_dn
        return brighter_than_dark(frame.image, self._dark(exposure_s), drift)

    def _check_schedule(self, rec) -> None:
        """A journaled capture must be the (stop, bulb) the schedule has at its index: a
        session begun by a version that ordered the captures otherwise is not resumed.
        """
        c = int(rec.capture)
        want = (int(self.stops[c]), int(self.lights_of[c])) if c < len(self.stops) else None
        if want != (int(rec.stop), int(rec.light)):
            raise SessionMismatch(
                f"{self.session.root}: capture {c} is journaled at stop {rec.stop} with bulb "
                f"{rec.light}, where this plan's schedule has "
                + ("no such capture" if want is None else f"stop {want[0]} with bulb {want[1]}")
                + ". The session was begun with another capture order (an earlier robogonio, "
                "or another schedule.order): it is not resumed. Start this scan in a new "
                "folder (--out)"
            )

    def _preview(self, c: int, frames) -> None:
        """A capture's first frame as a small PNG, written on the frames' thread (off the
        time between captures); a preview that could not be written is logged.
        """
        for done in [f for f in self._previews if f.done()]:
            self._previews.remove(done)
            if done.exception() is not None:
                self.session.log("warning", f"a preview was not written: {done.exception()}")
        path = self.session.root / "previews" / f"c{c:05d}.png"
        image, black = frames[0].image, self.sensor.black_level_dn
        size = PREVIEW_PX if kind_spec(self.kind).scan else None
        self._previews.append(self._writer().submit(write_preview, path, image, black, size))

    # The scan ------------------------------------------------------------------------

    def run(self) -> dict:
        """Acquire every capture not yet journaled and verified; return a summary."""
        from tqdm import tqdm

        total = len(self.stops)
        done = self.session.verified_captures()
        self._verify_darks(done)
        for rec in self.session.captures():
            self._check_schedule(rec)
            if rec.capture in done:
                self._journaled(rec)
        todo = [c for c in range(total) if c not in done]
        self.session.log("info", f"start: {len(done)} of {total} captures done, {len(todo)} to go")
        every = max(1, total // max(self.previews, 1))
        t0 = time.time()
        bar = tqdm(
            total=total,
            initial=total - len(todo),
            unit="capture",
            file=sys.stderr,
            disable=not self.progress or not progress_shown(),
            desc=self.kind,
        )
        try:
            for c in todo:
                frames, _ = self._capture(c)
                if c % every == 0:
                    self._preview(c, frames)
                bar.update(1)
            self._finish_pending()
        except (KeyboardInterrupt, SystemExit) as exc:
            self._close_writer()
            n = len(self.session.verified_captures())
            self.session.log(
                "warning", f"interrupted ({type(exc).__name__}): {n} of {total} captures done"
            )
            raise
        finally:
            self._close_writer()
            bar.close()
            self.lights.all_off()
        # The offline handshake: release the last stop once everything is stored (after a
        # failure the module is left waiting where the scan stopped).
        finish = getattr(self.robot, "finish", None)
        if finish is not None:
            try:
                finish()
            except HardwareFault as exc:
                self.session.log("warning", f"releasing the robot after the last stop: {exc}")
        self.session.log("info", f"complete: {total} captures")
        return {
            "captures": total,
            "acquired": len(todo),
            "already_done": len(done),
            "seconds": round(time.time() - t0, 2),
            "session": str(Path(self.session.root)),
        }
