"""The whole instrument on the simulated rig, in one call (paper Table 1).

``run_demo`` goes through every step a real scan takes, with the same code
and the same session files: plan -> checkerboard captures -> intrinsics and
hand-eye -> photometric axis refinement -> artifact captures and camera poses
-> mirror captures and bulb positions -> Spectralon scan -> material scan ->
reduction -> the fills (each ``FillMethod`` of ``robogonio.brdf.FILL_METHODS`` that
the demo runs). The twin's truth is read only afterwards,
by ``robogonio.workflows.score``, to say how far each result is from it; the one place
the twin stands in for the operator is the click on the sphere centres of the
first artifact image (``twin_annotation``).

Each step's compute time is measured; its robot time is modeled from the
plan (moves, settling, bulb switching, exposures).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robogonio.io.materials import DEFAULT_MATERIAL
from robogonio.io.summary import (
    BulbOffset,
    CalibrationFigures,
    DemoSummary,
    PlanFigures,
    Step,
    TruthErrors,
    write_summary,
)

__all__ = ["DEFAULT_MATERIAL", "DemoScans", "run_demo"]


def _robot_seconds(plan, kind, root) -> tuple[float, float]:
    """Modeled robot time of one session of ``kind`` along ``plan`` and of it the software's
    own share, s.
    """
    from robogonio.acquire import modeled_robot_time

    t = modeled_robot_time(plan, kind, root)
    return float(t["total_s"]), float(t["software_s"])


class _Steps:
    def __init__(self, log):
        self.rows, self.log = [], log

    def run(self, name, fn, robot=None):
        self.log(f"[{len(self.rows) + 1:2d}] {name} ...")
        t0 = time.perf_counter()
        out = fn()
        dt = time.perf_counter() - t0
        r = robot(out) if callable(robot) else robot
        r, sw = r if isinstance(r, tuple) else (r, None)
        self.rows.append(
            Step(name, round(dt, 2), None if r is None else float(r), None if sw is None else sw)
        )
        said = f" (robot time modeled {r / 60:.1f} min" if r else ""
        if r and sw is not None:
            said += f", the software's share {sw / r:.1%}"
        self.log(f"     done in {dt:.1f} s" + (said + ")" if r else ""))
        return out


@dataclass(frozen=True)
class DemoScans:
    """What the demo's scans are: a hemisphere grid of ``step_deg``, or, with ``captures``,
    a few-capture plan of that many captures (``robogonio.plan.captures``), for the
    material, reference, artifact and mirror scans alike; ``calibration_poses``
    checkerboard views; ``axis_evaluations``: the photometric axis refinement's rig
    evaluations per stage (``robogonio.workflows.calibration.refine_axis_session``);
    ``robot``: the arm that takes them (``[robot] model``, ``robogonio.plan.arms``; None:
    the default rig's IRB 1600), with the maker's data and its hemisphere centre;
    ``reference_step_deg``: the Spectralon scan on a grid of its own, that coarse, and
    interpolated at the material's captures as the day's reference
    (``robogonio.workflows.reduce.DayReference``; None: on the material's plan).
    """

    step_deg: float = 15.0
    captures: int | None = None
    calibration_poses: int = 20
    axis_evaluations: int = 6
    robot: str | None = None
    reference_step_deg: float | None = None

    def __post_init__(self):
        d = self.reference_step_deg
        if d is not None and not (np.isfinite(d) and d > 0):
            raise ValueError(f"the reference's grid step must be a positive angle, got {d}")


#: What the summary keeps of the reduction's report (the last with a day's reference).
SUMMARY_REDUCTION = (
    "pairs",
    "valid_per_channel",
    "median_rel_unc",
    "uncertainty",
    "reference_of_another_plan",
    "linearity",
    "stray_light",
)


def run_demo(
    out,
    material: str = DEFAULT_MATERIAL,
    seed: int = 0,
    scans: DemoScans | None = None,
    params=None,
    log=print,
    prior=None,
    report: bool = True,
) -> DemoSummary:
    """Run the instrument on the twin into ``out``; return the summary (also summary.json).

    ``scans``: the plans (``DemoScans``; default a 15 deg grid). A few-capture run's summary
    sets the fills' errors beside those of a dense 7.5 deg scan of the same material at
    sample level (``robogonio.workflows.score.sample_level_errors``).
    ``params``: the twin's world (``TwinParams``, e.g. from a twin file; default its
    defaults, at image scale 0.125).
    ``prior``: the PCA prior (``robogonio.brdf.pca.Prior``) of the fill and of a
    few-capture plan; default the shipped MERL fits' prior, built once and cached.
    ``report``: the renderings, the plots and ``report.html`` (False: the summary and the
    files of the measurement only, for sweeps of many runs).
    """
    from robogonio.io.materials import load_material
    from robogonio.render.report import write_report

    out = Path(out)
    if (out / "summary.json").exists():
        raise ValueError(f"{out} already holds a demo run; choose another --out")
    left = [n for n in ("sessions", "plan") if (out / n).exists()]
    if left:
        there = " and ".join(f"{n}/" for n in left)
        raise ValueError(
            f"{out} holds a demo run that did not finish, or one still running ({there} "
            f"{'is' if len(left) == 1 else 'are'} there; the demo does not resume): choose "
            "another --out, or delete it to start again"
        )
    brdf = load_material(material)  # fails early on an unknown material
    out.mkdir(parents=True, exist_ok=True)
    if params is None:
        from robogonio.rig.sim.twin import TwinParams

        params = TwinParams()
    run = _DemoRun(out, material, seed, params, log, prior)
    scans = scans if scans is not None else DemoScans()
    run.scans = scans
    if scans.robot is not None:
        from robogonio.plan.arms import config_for_arm

        run.cfg = config_for_arm(run.cfg, scans.robot)
    run.plan_scan(scans.step_deg, scans.calibration_poses, scans.captures)
    calib = run.calibrate()
    measured = run.measure(calib)
    summary = run.summary(brdf, calib, measured)
    write_summary(out / "summary.json", summary)
    if not report:
        return summary
    figures, viewer = run.steps.run(
        "renderings, plots and report",
        lambda: _figures_and_viewer(run, measured, brdf),
    )
    summary = dataclasses.replace(summary, steps=tuple(run.steps.rows))
    write_summary(out / "summary.json", summary)
    write_report(out / "report.html", summary, figures, viewer)
    return summary


class _DemoRun:
    """One demo run: the folder, the twin's settings and the steps taken so far."""

    def __init__(self, out: Path, material, seed, params, log, prior=None):
        from robogonio.config import default_config

        self.out, self.ses, self.material, self.seed = out, out / "sessions", material, seed
        self.cfg = default_config()
        self.params = params
        self.steps = _Steps(log)
        self.progress = True  # a bar under a long step's line (robogonio.progress)
        self._prior = prior
        self.scans = DemoScans()

    def prior(self):
        """The PCA prior given, or the shipped one (built on the first run, then cached)."""
        if self._prior is None:
            from robogonio.io.prior import load_or_build_prior
            from robogonio.progress import terminal_progress

            self._prior = load_or_build_prior(progress=terminal_progress("prior build"))
        return self._prior

    def acquire(self, name, plan, kind, root, **extra):
        from robogonio.acquire import AcquireOptions, acquire_twin

        options = AcquireOptions(progress=self.progress)
        kw = {"seed": self.seed, "params": self.params, "options": options}
        return self.steps.run(
            name,
            lambda: acquire_twin(plan, kind, root, **kw, **extra),
            robot=lambda _: _robot_seconds(plan, kind, root),
        )

    def plan_scan(self, step_deg, calibration_poses, captures=None) -> None:
        from robogonio.io.plan import write_plan
        from robogonio.plan import make_plan
        from robogonio.plan.calibration import calibration_plan
        from robogonio.progress import terminal_progress

        cfg = self.cfg
        self.step_deg, self.captures, extra = step_deg, captures, None
        if captures is None:
            self.plan = self.steps.run(
                "plan the hemisphere", lambda: make_plan(cfg, step_deg=step_deg)
            )
        else:
            from robogonio.plan.captures import plan_captures

            prior = self.prior()
            self.plan, design = self.steps.run(
                f"plan {captures} captures for the PCA fill",
                lambda: plan_captures(
                    cfg, captures, prior, progress=terminal_progress("captures chosen")
                ),
            )
            extra = {"design": design.to_dict()}
        write_plan(self.plan, self.out / "plan", extra)
        self.cb_plan = calibration_plan(cfg, calibration_poses, seed=self.seed)

    def calibrate(self) -> dict:
        """Checkerboard, optical axis, artifact and mirror: each session and its result."""
        from robogonio.progress import terminal_progress
        from robogonio.workflows.calibration import (
            calibrate_artifact_session,
            calibrate_checkerboard_session,
            calibrate_mirror_session,
            refine_axis_session,
            twin_annotation,
        )

        steps = self.steps
        cb, art, mir = self.ses / "checkerboard", self.ses / "artifact", self.ses / "mirror"
        self.acquire("checkerboard captures", self.cb_plan, "checkerboard", cb)
        board = steps.run(
            "intrinsics and hand-eye (Liang-Mao, reprojection refinement)",
            lambda: calibrate_checkerboard_session(cb, method="reprojection"),
        )
        refine, photo = steps.run(
            "photometric refinement of the optical axis",
            lambda: refine_axis_session(
                cb,
                max_evaluations=self.scans.axis_evaluations,
                progress=terminal_progress("rig evaluations (at most)"),
            ),
            robot=lambda r: r[1]["robot_s"],
        )
        cal = cb / "calibration"
        self.acquire("artifact captures", self.plan, "artifact", art)
        _, poses = steps.run(
            "camera poses from the artifact",
            lambda: calibrate_artifact_session(art, twin_annotation(art), calibration=cal),
        )
        self.acquire("mirror captures", self.plan, "mirror", mir)
        _, bulbs = steps.run(
            "bulb positions through the mirror",
            lambda: calibrate_mirror_session(
                mir, calibration=cal, poses=art / "calibration" / "poses.json"
            ),
        )
        return {
            "checkerboard": cb,
            "artifact": art,
            "mirror": mir,
            "board": board,
            "refine": refine,
            "photo": photo,
            "poses": poses,
            "bulbs": bulbs,
        }

    def measure(self, calib: dict) -> dict:
        """Spectralon and material scans, the reduction and the fills."""
        from robogonio.io import write_samples
        from robogonio.io.calibration import write_calibration
        from robogonio.io.samples import write_budget
        from robogonio.progress import terminal_progress
        from robogonio.workflows.calibration import combined_calibration
        from robogonio.workflows.reduce import reduce_sessions

        out, steps = self.out, self.steps
        ref, mat = self.ses / "spectralon", self.ses / "material"
        reference = self._reference(ref, calib["checkerboard"] / "calibration")
        parts = {
            "poses": calib["artifact"] / "calibration" / "poses.json",
            "bulbs": calib["mirror"] / "calibration" / "bulbs.json",
        }
        stray = self._stray(ref, combined_calibration(calib["checkerboard"] / "calibration",
                                                      **parts))  # fmt: skip
        self.acquire(
            f"material scan ({self.material})", self.plan, "material", mat, material=self.material
        )
        calibration = combined_calibration(
            calib["checkerboard"] / "calibration", **parts, stray=stray
        )
        write_calibration(out / "calibration.json", calibration)
        samples, red = steps.run(
            "reduction to BRDF samples",
            lambda: reduce_sessions(
                mat, reference, calibration, progress=terminal_progress("reduction")
            ),
        )
        write_samples(out / "samples.csv", samples)
        write_budget(out / "budget.csv", samples)
        return {
            "material": mat,
            "samples": samples,
            "reduction": red,
            "fills": self.fill(samples),
        }

    def _reference(self, ref, cal):
        """The Spectralon scan: on the material's plan, or on a coarser grid of its own as the
        day's reference (``DemoScans.reference_step_deg``), with the camera poses of an
        artifact scan on that grid (``cal``: the checkerboard's calibration folder); what
        the reduction divides by.
        """
        from robogonio.plan import make_plan
        from robogonio.workflows.calibration import calibrate_artifact_session, twin_annotation
        from robogonio.workflows.reduce import day_reference

        step = self.scans.reference_step_deg
        self.ref_plan = self.plan
        if step is None:
            self.acquire("Spectralon scan", self.plan, "spectralon", ref)
            return ref
        plan = self.ref_plan = make_plan(self.plan.config, step_deg=step)
        self.acquire(
            f"Spectralon scan ({step:g} deg, the day's reference)", plan, "spectralon", ref
        )
        art = self.ses / "artifact_reference"
        self.acquire(f"artifact captures ({step:g} deg, the day reference's grid)", plan,
                     "artifact", art)  # fmt: skip
        self.steps.run(
            "camera poses of the day reference's grid",
            lambda: calibrate_artifact_session(art, twin_annotation(art), calibration=cal),
        )
        return day_reference(ref, art / "calibration" / "poses.json")

    def _stray(self, ref, calibration):
        """The light-trap scan on the reference's plan, right after the reference, and the
        cell's stray light from it (``calibrate_trap_session``): its stray.json. The regions'
        geometry is ``calibration``'s, without its camera poses where the reference has a
        plan of its own (they are the material plan's).
        """
        import dataclasses

        from robogonio.workflows.calibration import calibrate_trap_session

        trap = self.ses / "light_trap"
        self.acquire("light-trap scan (the cell's stray light)", self.ref_plan, "light_trap",
                     trap)  # fmt: skip
        if self.ref_plan is not self.plan:
            calibration = dataclasses.replace(
                calibration, stop_cam2sample=None, stop_pose_cov=None, stop_plan_digest=None
            )
        _, _, out = self.steps.run(
            "stray light through the light trap",
            lambda: calibrate_trap_session(trap, ref, calibration),
        )
        return out

    def fill(self, samples) -> dict:
        """Every fill the demo runs (``FillMethod.in_demo``), each as ``brdf_NAME.binary``."""
        from robogonio.brdf import FILL_METHODS, fill_cube
        from robogonio.io.writers import CUBE_WRITERS

        cubes, prior = {}, None
        for name, m in FILL_METHODS.items():
            if not m.in_demo:
                continue
            if m.needs_prior and prior is None:
                prior = self.steps.run("PCA prior (cached after the first run)", self.prior)
            cubes[name] = self.steps.run(
                f"{m.label} fill", lambda n=name, p=prior: fill_cube(samples, n, p)
            )
            for w in CUBE_WRITERS.values():  # every format the demo writes
                if w.in_demo:
                    w.write(self.out / f"brdf_{name}{w.suffix}", cubes[name], samples.channels)
        return cubes

    def summary(self, brdf, calib: dict, measured: dict) -> DemoSummary:
        """The run's figures, and each result scored against the twin's truth."""
        cfg = self.cfg
        scale = self.params.scale
        order = cfg.schedule.order if self.captures is None else "per-stop"
        return DemoSummary(
            material=self.material,
            seed=self.seed,
            step_deg=self.step_deg,
            captures=self.captures,
            image_size=(round(cfg.camera.width_px * scale), round(cfg.camera.height_px * scale)),
            steps=tuple(self.steps.rows),
            plan=PlanFigures(
                stops=len(self.plan.stops),
                captures=int(self.plan.keep.sum()),
                modeled_s=round(self.plan.durations[order]["total_s"], 1),
            ),
            calibration=CalibrationFigures(
                intrinsics_rms_px=float(calib["board"]["intrinsics"].rms_px),
                intrinsics_std_px=_intrinsics_std(calib["board"]["intrinsics"]),
                photometric_energy=(calib["refine"].energy_before, calib["refine"].energy_after),
                pose_images_failed=len(calib["poses"]["failed"]),
                bulbs_nominal_kept=tuple(calib["bulbs"]["nominal_bulbs"]),
                bulbs_used=tuple(np.flatnonzero(self.plan.keep.any(axis=0)).tolist()),
                bulbs_from_nominal=self._bulbs_from_nominal(calib["bulbs"]),
            ),
            reduction={
                k: measured["reduction"][k] for k in SUMMARY_REDUCTION if k in measured["reduction"]
            },
            errors=self._errors(brdf, calib, measured),
        )

    def _errors(self, brdf, calib: dict, measured: dict) -> TruthErrors:
        """Each result against the twin's truth (``robogonio.workflows.score``)."""
        from robogonio.workflows import score

        board, refine = calib["board"], calib["refine"]
        cb, art, mir = calib["checkerboard"], calib["artifact"], calib["mirror"]
        measured["truth_cube"] = truth_cube = score.true_cube(brdf)
        return TruthErrors.from_dict(
            {
                "handeye": score.handeye_errors(cb, board["cam2flange"]),
                "handeye_after_photometric": score.handeye_errors(cb, refine.cam2flange),
                "optical_axis_after_photometric": score.axis_errors(cb, calib["photo"])[
                    "axis_error_after"
                ],
                "camera_poses": score.pose_errors(art, art / "calibration" / "poses.json"),
                "bulbs": score.bulb_errors(mir, mir / "calibration" / "bulbs.json"),
                "samples": score.sample_errors(measured["material"], measured["samples"], brdf),
                "coverage": score.coverage(measured["samples"], brdf),
                "fills": score.fill_errors(measured["fills"], truth_cube),
                **self._dense_comparison(brdf, truth_cube),
            }
        )

    def _bulbs_from_nominal(self, bulbs: dict) -> tuple:
        """Each calibrated bulb's distance from its nominal position, mm, and its standard
        uncertainty.
        """
        nominal = self.plan.light_pos_sample
        return tuple(
            BulbOffset(
                bulb=int(b["bulb"]),
                offset_mm=float(np.linalg.norm(np.subtract(b["position_mm"], nominal[b["bulb"]]))),
                std_mm=float(b["std_mm"]),
            )
            for b in bulbs["bulbs"]
            if b["status"] != "nominal"
        )

    def _dense_comparison(self, brdf, truth) -> dict:
        """A few-capture run's fills beside a dense 7.5 deg scan's, both at sample level."""
        if self.captures is None:
            return {}
        from robogonio.plan import make_plan
        from robogonio.workflows import score

        prior = self.prior()
        dense = make_plan(self.cfg, step_deg=7.5)
        return {
            "sample_level": {
                "this_plan": score.sample_level_errors(self.plan, brdf, prior, truth),
                "dense_7.5deg": score.sample_level_errors(dense, brdf, prior, truth),
                "dense_7.5deg_modeled_s": round(dense.durations["per-stop"]["total_s"], 1),
            }
        }


def _intrinsics_std(intr) -> tuple | None:
    """The stated std of fx, fy, cx, cy (px), or None where the fit gave none."""
    std = intr.std
    return tuple(round(std[k], 4) for k in ("fx", "fy", "cx", "cy")) if std else None


def _truth_and_fills(measured: dict, brdf) -> tuple[dict, dict]:
    """The truth and each fill by label, as BRDFs and as MERL cubes, for the figures."""
    from robogonio.brdf import fill_method
    from robogonio.brdf.merl import MerlBRDF

    fills = {fill_method(n).label: cube for n, cube in measured["fills"].items()}
    brdfs = {"truth": brdf, **{label: MerlBRDF(cube) for label, cube in fills.items()}}
    return brdfs, {"truth": measured["truth_cube"], **fills}


#: The model fitted to the demo's PCA fill for the report's viewer, and at how many cells.
VIEWER_FIT, VIEWER_FIT_CELLS = "principled", 5000


def _figures_and_viewer(run, measured: dict, brdf) -> tuple:
    """The report's figures and its interactive viewer of the truth, the fills, a fit of the
    PCA fill (``VIEWER_FIT``: what a renderer would take) and the samples; the fit is also
    rendered beside the fill it was fitted to.
    """
    from robogonio.brdf import fill_method
    from robogonio.brdf.fit import FIT_MODELS, fit_brdf
    from robogonio.brdf.merl import MerlBRDF
    from robogonio.render.figures import fit_comparison
    from robogonio.render.viewer import viewer_section

    figures = _figures(run, measured, brdf)
    brdfs, _ = _truth_and_fills(measured, brdf)
    cube = measured["fills"].get("pca")
    if cube is not None:
        fit = fit_brdf(cube, VIEWER_FIT, cells=VIEWER_FIT_CELLS)
        model = FIT_MODELS[VIEWER_FIT]
        brdfs[f"{VIEWER_FIT} fit"] = fitted = lambda wi, wo: model(fit.parameters, wi, wo)
        label = f"{VIEWER_FIT} fit of the {fill_method('pca').label} fill"
        at = 1 + max((k for k, f in enumerate(figures) if f[0] == "Renderings"), default=-1)
        figures[at:at] = fit_comparison(run.out / "figures", MerlBRDF(cube), fitted, label)
    return figures, viewer_section(brdfs, measured["samples"])


def _figures(run: _DemoRun, measured: dict, brdf) -> list:
    """The run's figures (``robogonio.render.figures.demo_figures``), from its results and
    the material session's sweep of bulbs at its middle stop.
    """
    from robogonio.acquire import session_sensor
    from robogonio.acquire.session import Session, read_image
    from robogonio.render.figures import Sweep, demo_figures

    brdfs, cubes = _truth_and_fills(measured, brdf)
    mat_root = measured["material"]
    with Session.open(mat_root) as s:
        recs, info = s.captures(), s.info
    stop = recs[len(recs) // 2].stop
    at = [r for r in recs if r.stop == stop]
    sweep = Sweep(
        stop=stop,
        images=[read_image(mat_root / r.images[0]) for r in at],
        exposures_s=[r.exposures_s[0] for r in at],
        black_dn=float(session_sensor(info).black_level_dn),
        bulbs=[r.light for r in at],
    )
    f6 = run.ses / "checkerboard" / "calibration" / "fig6_difference.png"
    fig = run.out / "figures"
    fig.mkdir(exist_ok=True)
    return demo_figures(fig, run.plan, measured["samples"], brdfs, cubes, sweep, f6)
