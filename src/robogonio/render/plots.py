"""Plots of plans and results, written as PNG with matplotlib's Agg backend."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robogonio.frames import invert_transform, transform_points

__all__ = [
    "hemisphere_xy",
    "plot_albedo",
    "plot_captures",
    "plot_coverage",
    "plot_difference_images",
    "plot_half_diff",
    "plot_polar_slices",
    "plot_stray",
    "plot_trajectory",
    "require_matplotlib",
    "sweep_image",
]


def require_matplotlib():
    """Import matplotlib with the Agg backend, or explain how to install it."""
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise ImportError("plots need matplotlib: pip install 'robogonio[plot]'") from exc
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def plot_trajectory(plan, path: str | Path, axis_mm: float = 60.0) -> Path:
    """3-D plot of the camera stops like the paper's Fig. 3, saved as PNG.

    Each stop is a dot with a line along its optical axis toward the centre;
    the centre, the light arch and the path are drawn; base frame, mm.
    """
    plt = require_matplotlib()
    ik = plan.ik
    p = ik.cam2base[:, :3, 3]
    z = ik.cam2base[:, :3, 2]
    centre = plan.sample2base[:3, 3]
    lights = transform_points(plan.sample2base, plan.light_pos_sample)
    fig = plt.figure(figsize=(8, 7), dpi=150)
    ax = fig.add_subplot(projection="3d")
    ax.plot(*p.T, color="0.75", lw=0.6, label="path")
    sc = ax.scatter(
        *p.T, c=np.degrees(ik.margin), cmap="viridis", s=12, label="camera stops (colour: margin)"
    )
    fig.colorbar(sc, ax=ax, shrink=0.6, pad=0.1, label="stop's joint-limit margin, deg")
    tips = p + axis_mm * z
    for i, (a, b) in enumerate(zip(p, tips, strict=True)):
        label = f"optical axes ({axis_mm:g} mm)" if i == 0 else None
        ax.plot(*np.stack([a, b]).T, color="tab:red", lw=0.5, label=label)
    ax.scatter(*centre, color="k", marker="x", s=60, label="centre")
    ax.plot(*lights.T, color="tab:orange", lw=1.0)
    ax.scatter(*lights.T, color="tab:orange", s=18, label="lights")
    ax.scatter(0, 0, 0, color="tab:blue", marker="^", s=50, label="robot base")
    pts = np.vstack([p, lights, centre[None], np.zeros((1, 3))])
    mid, half = (pts.max(0) + pts.min(0)) / 2, (pts.max(0) - pts.min(0)).max() / 2
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    s = plan.summary()
    ax.set_title(
        f"{s['stops']} stops, {s['captures']} captures; worst singularity margin "
        f"{s['worst_wrist_margin_deg']:.1f} deg, joint margin "
        f"{s['worst_joint_margin_deg']:.1f} deg",
        fontsize=9,
    )
    ax.legend(loc="upper left", fontsize=7)
    ax.view_init(elev=25, azim=-60)
    path = Path(path)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path


def hemisphere_xy(p_sample):
    """Directions from the sample centre to points (sample frame, mm) on a flat map of the
    hemisphere: polar angle from the normal as radius (deg), azimuth as angle.
    """
    d = p_sample / np.linalg.norm(p_sample, axis=-1, keepdims=True)
    theta = np.degrees(np.arccos(np.clip(d[..., 2], -1, 1)))
    phi = np.arctan2(d[..., 1], d[..., 0])
    return np.stack([theta * np.cos(phi), theta * np.sin(phi)], axis=-1)


def plot_captures(plan, path: str | Path) -> Path:
    """The plan's captures on the hemisphere, seen from above the sample: each camera stop
    coloured by the bulbs it captures with, the tour through the stops, and each bulb of
    the arch sized by the captures that use it. Polar angle from the normal as radius.
    """
    plt = require_matplotlib()
    base2sample = invert_transform(plan.sample2base)
    cam = hemisphere_xy(transform_points(base2sample, plan.ik.cam2base[:, :3, 3]))
    bulbs = hemisphere_xy(plan.light_pos_sample)
    per_stop = plan.keep.sum(axis=1)
    per_bulb = plan.keep.sum(axis=0)
    _, first = np.unique(plan.schedule.stop, return_index=True)
    tour = plan.schedule.stop[np.sort(first)]  # the stops in the order of their first visit
    fig, ax = plt.subplots(figsize=(6.2, 5.4), dpi=150)
    for r in (30, 60, 90):
        t = np.linspace(0, 2 * np.pi, 200)
        ax.plot(r * np.cos(t), r * np.sin(t), color="0.85", lw=0.6)
        ax.annotate(f"{r} deg", (r * np.cos(0.3), r * np.sin(0.3)), fontsize=7, color="0.5")
    ax.plot(*cam[tour].T, color="0.6", lw=0.6, label="tour (first visits)")
    from matplotlib.colors import BoundaryNorm

    lo, hi = int(per_stop.min()), int(per_stop.max())
    bounds = np.arange(lo - 0.5, hi + 1.5)  # one colour per whole count
    cmap = plt.get_cmap("viridis", len(bounds) - 1)
    sc = ax.scatter(*cam.T, c=per_stop, cmap=cmap, norm=BoundaryNorm(bounds, cmap.N), s=22,
                    zorder=3, label="camera stops")  # fmt: skip
    ticks = np.unique(np.linspace(lo, hi, min(hi - lo + 1, 8)).round().astype(int))
    fig.colorbar(sc, ax=ax, shrink=0.8, ticks=ticks, label="captures at the stop (bulbs lit)")
    used = per_bulb > 0
    ax.scatter(*bulbs[~used].T, marker="*", color="0.7", s=40, label="bulbs not used")
    ax.scatter(
        *bulbs[used].T,
        marker="*",
        color="tab:orange",
        s=40 + 160 * per_bulb[used] / max(1, per_bulb.max()),
        edgecolor="k",
        lw=0.4,
        zorder=4,
        label="bulbs (size: captures)",
    )
    ax.set_aspect("equal")
    ax.set_xlim(-95, 95)
    ax.set_ylim(-95, 95)
    ax.set_xlabel("theta cos phi, deg (sample frame x)")
    ax.set_ylabel("theta sin phi, deg (sample frame y)")
    ax.set_title(
        f"{int(plan.keep.sum())} captures at {len(plan.stops)} stops, "
        f"{int(used.sum())} of {len(used)} bulbs",
        fontsize=9,
    )
    ax.legend(loc="lower left", fontsize=7, framealpha=0.9)
    path = Path(path)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path


def _f(brdf):
    from robogonio.brdf.merl import lookup

    return (lambda wi, wo: lookup(brdf, wi, wo)) if isinstance(brdf, np.ndarray) else brdf


def plot_polar_slices(samples, brdfs: dict, path, thetas_deg=(0, 30, 60), channels=(0, 1, 2)):
    """In-plane slices: BRDF against the signed outgoing angle (positive: forward, the
    mirror side) for several incidence angles (columns) and channels (rows), the measured
    samples near the plane of incidence (``samples``, when given) as dots over each BRDF of
    ``brdfs`` (name -> cube or callable).
    """
    from robogonio.frames import cartesian_from_spherical, spherical_from_cartesian

    plt = require_matplotlib()
    nr, nc = len(channels), len(thetas_deg)
    fig, axes = plt.subplots(nr, nc, figsize=(4.0 * nc, 2.9 * nr), squeeze=False, sharex=True)
    to = np.radians(np.linspace(-89, 89, 357))
    if samples is not None:
        _, ti, pi_ = spherical_from_cartesian(samples.wi)
        _, tso, pso = spherical_from_cartesian(samples.wo)
        dphi = np.angle(np.exp(1j * (pso - pi_)))  # outgoing azimuth relative to the incoming
    for col, t in enumerate(thetas_deg):
        wi = np.broadcast_to(cartesian_from_spherical(1.0, np.radians(t), np.pi), (len(to), 3))
        wo = cartesian_from_spherical(1.0, np.abs(to), np.where(to >= 0, 0.0, np.pi))
        curves = {name: _f(b)(wi, wo) for name, b in brdfs.items()}
        for row, ch in enumerate(channels):
            ax = axes[row, col]
            for name, v in curves.items():
                ax.semilogy(np.degrees(to), np.clip(v[:, ch], 1e-4, None), label=name)
            if samples is not None:
                near = (np.abs(np.degrees(ti) - t) < 4) & samples.valid[:, ch]
                fwd = near & (np.abs(np.abs(dphi) - np.pi) < np.radians(12))
                back = near & (np.abs(dphi) < np.radians(12))
                x = np.concatenate([np.degrees(tso[fwd]), -np.degrees(tso[back])])
                y = np.concatenate([samples.values[fwd, ch], samples.values[back, ch]])
                ax.semilogy(x, np.clip(y, 1e-4, None), "k.", ms=4, label="measured samples")
            ax.set_title(f"{'RGB'[ch]}, theta_i = {t} deg", fontsize=9)
            ax.grid(alpha=0.3)
            if col == 0:
                ax.set_ylabel(f"BRDF {'RGB'[ch]}, 1/sr")
            if row == nr - 1:
                ax.set_xlabel("theta_o, deg (+ forward)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=150, bbox_inches="tight")
    plt.close(fig)
    return Path(path)


def plot_half_diff(cubes: dict, path, channel: int = 1, phi_d_deg: float = 90.0):
    """theta_h x theta_d images of log10 BRDF at one phi_d, one per cube, on axes in degrees
    (theta_h on the cube's square-root scale, ticks labelled in degrees), every panel masked
    where any cube has no value, one colour scale for all.
    """
    from robogonio.brdf.merl import index_from_angles

    plt = require_matplotlib()
    fig, axes = plt.subplots(1, len(cubes), figsize=(3.8 * len(cubes), 3.8), squeeze=False)
    axes = axes[0]
    _, _, k = index_from_angles(0.0, 0.0, np.radians(phi_d_deg))
    raw = [np.asarray(c, float)[:, :, int(k), channel] for c in cubes.values()]
    masked = np.zeros(raw[0].shape, bool)
    for r in raw:
        masked |= ~np.isfinite(r) | (r <= 0)
    imgs = [np.where(masked, np.nan, np.log10(np.clip(r, 1e-4, None))) for r in raw]
    lo = min(np.nanpercentile(i, 1) for i in imgs)
    hi = max(np.nanpercentile(i, 99.5) for i in imgs)
    n_h = raw[0].shape[0]
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.6")
    ticks_deg = np.array([0, 2, 10, 25, 45, 90])
    ticks = np.sqrt(ticks_deg / 90.0) * n_h  # the cube's theta_h index: sqrt(theta_h / 90) n
    for ax, (name, img) in zip(axes, zip(cubes, imgs, strict=True), strict=True):
        im = ax.imshow(img.T, origin="lower", vmin=lo, vmax=hi, cmap=cmap,
                       extent=(0, n_h, 0, 90), aspect=n_h / 90)  # fmt: skip
        ax.set_title(name)
        ax.set_xticks(ticks, [f"{t:g}" for t in ticks_deg])
        ax.set_xlabel("theta_h, deg (square-root scale)")
    axes[0].set_ylabel("theta_d, deg")
    fig.colorbar(im, ax=list(axes), label=f"log10 BRDF, 1/sr ({'RGB'[channel]})", shrink=0.8)
    fig.suptitle(f"phi_d = {phi_d_deg:g} deg; grey: no value in some cube", fontsize=9)
    fig.savefig(path, dpi=150, bbox_inches="tight")
    plt.close(fig)
    return Path(path)


def plot_albedo(brdfs: dict, path):
    """Directional albedo against incidence angle (green), one line per BRDF."""
    from robogonio.brdf.checks import directional_albedo

    plt = require_matplotlib()
    t = np.radians(np.arange(0, 86, 5.0))
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for name, b in brdfs.items():
        ax.plot(np.degrees(t), directional_albedo(b, t, 45, 90)[:, 1], label=name)
    ax.axhline(1.0, color="k", lw=0.5)
    ax.set_xlabel("theta_i, deg")
    ax.set_ylabel("directional albedo (green)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=150, bbox_inches="tight")
    plt.close(fig)
    return Path(path)


def plot_coverage(samples, path):
    """Where the valid samples lie in (theta_h, theta_d)."""
    from robogonio.brdf.coords import half_diff_from_in_out

    plt = require_matplotlib()
    th, _, td, _ = half_diff_from_in_out(samples.wi, samples.wo)
    ok = samples.valid.all(axis=1)
    fig, ax = plt.subplots(figsize=(4.6, 3.8))
    h = ax.hist2d(
        np.degrees(th[ok]), np.degrees(td[ok]), bins=[30, 30], range=[[0, 90], [0, 90]], cmin=1
    )
    fig.colorbar(h[3], ax=ax, label="samples")
    ax.set_xlabel("theta_h, deg")
    ax.set_ylabel("theta_d, deg")
    ax.set_title(f"{int(ok.sum())} valid samples")
    fig.tight_layout()
    fig.savefig(path, dpi=150, bbox_inches="tight")
    plt.close(fig)
    return Path(path)


def plot_stray(report: dict, path, channel: int = 1):
    """A light trap's stray light (``measure_stray``'s report): each capture's fraction by
    bulb, one marker per stop, against the fit and its standard uncertainty (the band).
    """
    plt = require_matplotlib()
    rows = report["per_capture"]
    fig, ax = plt.subplots(figsize=(5.2, 3.4))
    for k, stop in enumerate(sorted({r["stop"] for r in rows})):
        mine = [r for r in rows if r["stop"] == stop and r["fraction"][channel] is not None]
        ax.plot([r["light"] for r in mine], [1e4 * r["fraction"][channel] for r in mine],
                "os^dv"[k % 5], label=f"stop {stop}", ls="none")  # fmt: skip
    f, u = 1e4 * report["stray_fraction"][channel], 1e4 * report["stray_std"][channel]
    ax.axhline(f, color="k", lw=1, label=f"fit {f:.2f} +- {u:.2f} x 1e-4")
    ax.axhspan(f - u, f + u, color="k", alpha=0.12, lw=0)
    ax.set_xlabel("bulb")
    ax.set_ylabel("stray light, 1e-4 of a white diffuser")
    ax.set_title(f"light trap, {report['captures']} captures (channel {channel})")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=150, bbox_inches="tight")
    plt.close(fig)
    return Path(path)


def plot_uncertainty(samples, path, channel: int = 1):
    """The budget over (theta_h, theta_d): the median expanded uncertainty U (k = 2) of the
    valid samples per cell, and which term dominates each sample.
    """
    from scipy.stats import binned_statistic_2d

    from robogonio.brdf.budget import TERMS
    from robogonio.brdf.coords import half_diff_from_in_out

    plt = require_matplotlib()
    th, _, td, _ = half_diff_from_in_out(samples.wi, samples.wo)
    th, td = np.degrees(th), np.degrees(td)
    ok = samples.valid[:, channel] & np.isfinite(samples.rel_unc[:, channel])
    U = 200 * samples.rel_unc[ok, channel]
    name = "RGB"[channel]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10.5, 4.2))
    st = binned_statistic_2d(th[ok], td[ok], U, "median", bins=18, range=[[0, 90], [0, 90]])
    cells = st.statistic
    # A robust range on a log scale: U spans decades (a diffuse cell's 2 % to a grazing
    # corner's tens of %), and the few cells above the 95th percentile would take the
    # whole scale; they are marked instead.
    from matplotlib.colors import LogNorm

    fin = cells[np.isfinite(cells) & (cells > 0)]
    top = float(np.percentile(fin, 95)) if len(fin) else 1.0
    low = min(float(np.percentile(fin, 2)) if len(fin) else 0.1, top / 10)
    im = a.imshow(cells.T, origin="lower", extent=(0, 90, 0, 90), aspect="equal",
                  cmap="viridis", norm=LogNorm(vmin=max(low, 1e-3), vmax=top))  # fmt: skip
    fig.colorbar(im, ax=a, label=f"median U (k = 2), %, {name} (log scale)", extend="both")
    hi = np.argwhere(cells > top)
    if len(hi):
        step = st.x_edge[1] - st.x_edge[0]
        cx, cy = st.x_edge[hi[:, 0]] + step / 2, st.y_edge[hi[:, 1]] + step / 2
        a.scatter(cx, cy, marker="x", color="r", s=16, lw=1.0, label=f"above {top:.3g} %")
        a.legend(fontsize=7, loc="upper right")
    a.set_title("expanded uncertainty")
    if samples.budget is not None:
        dom = samples.budget.dominant[ok, channel]
        cmap = plt.get_cmap("tab10")
        for i, t in enumerate(TERMS):
            m = dom == i
            if m.any():
                b.scatter(th[ok][m], td[ok][m], s=6, color=cmap(i), label=t.replace("_", " "))
        b.legend(fontsize=7, markerscale=2, loc="upper right")
    b.set_title(f"dominant term, {name}")
    return _save_half_diff_pair(fig, (a, b), path)


def plot_ratio_to_truth(samples, brdf, path, channel: int = 1, full_scale: float = 0.1):
    """Measured over true BRDF at the reported directions, each valid sample a dot over
    (theta_h, theta_d), and the same divided by the sample's expanded uncertainty (2 u):
    where the budget covers the error (|z| <= 1) and where it does not.
    """
    from robogonio.brdf.coords import half_diff_from_in_out

    plt = require_matplotlib()
    th, _, td, _ = half_diff_from_in_out(samples.wi, samples.wo)
    th, td = np.degrees(th), np.degrees(td)
    f_true = np.asarray(brdf(samples.wi, samples.wo), float)[:, channel]
    ok = samples.valid[:, channel] & (f_true > 0)
    r = samples.values[ok, channel] / f_true[ok] - 1
    u = samples.rel_unc[ok, channel]
    with np.errstate(divide="ignore", invalid="ignore"):  # samples that state no uncertainty
        z = np.where(u > 0, r / (2 * u), np.nan)
    name = "RGB"[channel]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10.5, 4.2))
    sa = a.scatter(th[ok], td[ok], c=100 * r, s=7, cmap="RdBu_r", vmin=-100 * full_scale,
                   vmax=100 * full_scale)  # fmt: skip
    fig.colorbar(sa, ax=a, label=f"measured / true - 1, %, {name}")
    a.set_title("samples against the truth")
    stated = np.isfinite(z)
    sb = b.scatter(th[ok][stated], td[ok][stated], c=z[stated], s=7, cmap="RdBu_r", vmin=-2,
                   vmax=2)  # fmt: skip
    fig.colorbar(sb, ax=b, label="error / (2 u)")
    within = f"{np.mean(np.abs(z[stated]) <= 1):.1%} within" if stated.any() else "none stated"
    b.set_title(f"error over its expanded uncertainty ({name}): {within}", fontsize=9)
    return _save_half_diff_pair(fig, (a, b), path)


def _save_half_diff_pair(fig, axes, path) -> Path:
    """Both panels on (theta_h, theta_d) in degrees, equal scales; saved at 150 dpi."""
    for ax in axes:
        ax.set_xlim(0, 90)
        ax.set_ylim(0, 90)
        ax.set_aspect("equal")
        ax.set_xlabel("theta_h, deg")
        ax.set_ylabel("theta_d, deg")
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    fig.clf()
    import matplotlib.pyplot as plt

    plt.close(fig)
    return Path(path)


def sweep_image(images, path, crop: int | None = None, exposures_s=None, black_dn=0.0, labels=None):
    """One stop's captures under the sweep of bulbs, cropped about the image centre and
    tiled in bulb order (like the paper's Fig. 4, right), on one common scale: each frame
    as its rate (DN/s, black removed, over ``exposures_s``) against the brightest tile's, in
    display colour (gamma 2.2), each tile labelled (``labels``, e.g. the bulb).
    """
    import cv2

    rates = []
    for n, img in enumerate(images):
        x = np.asarray(img, float) - black_dn
        h, w = x.shape[:2]
        c = crop or min(h, w) // 2
        x = x[h // 2 - c // 2 : h // 2 + c // 2, w // 2 - c // 2 : w // 2 + c // 2]
        rates.append(x / (exposures_s[n] if exposures_s is not None else 1.0))
    top = max(max(float(np.percentile(r, 99.5)) for r in rates), 1e-12)
    tiles = []
    for n, r in enumerate(rates):
        t = np.ascontiguousarray((np.clip(r / top, 0, 1) ** (1 / 2.2) * 255).astype(np.uint8))
        text = str(labels[n]) if labels is not None else str(n)
        scale = max(0.35, t.shape[0] / 160)
        cv2.putText(t, text, (4, int(18 * scale)), cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale,
                    (255, 255, 255), 1, cv2.LINE_AA)  # fmt: skip
        tiles.append(t)
    cols = int(np.ceil(np.sqrt(len(tiles))))
    rows = int(np.ceil(len(tiles) / cols))
    th, tw = tiles[0].shape[:2]
    sheet = np.zeros((rows * th, cols * tw, 3), np.uint8)
    for i, t in enumerate(tiles):
        r, c = divmod(i, cols)
        sheet[r * th : (r + 1) * th, c * tw : (c + 1) * tw] = t
    cv2.imwrite(str(path), sheet[..., ::-1])
    return Path(path)


def plot_difference_images(result, K, half_crop: int, path) -> None:
    """The paper's Fig. 6: |M0 - M90'| in the crop before and after the refinement
    (``robogonio.calib.photometric.AxisRefinement``), as PNG.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from robogonio.calib.photometric import roll_crops

    pp = np.asarray(K, float)[:2, 2]
    diffs = [
        np.abs(np.subtract(*roll_crops(*imgs, pp, half_crop)))
        for imgs in (result.images_before, result.images_after)
    ]
    vmax = float(np.percentile(diffs[0], 99.5))
    fig, axes = plt.subplots(1, 2, figsize=(9, 4.4), constrained_layout=True)
    for ax, d, title, e in zip(
        axes,
        diffs,
        ("before", "after"),
        (result.energy_before, result.energy_after),
        strict=True,
    ):
        im = ax.imshow(d, cmap="magma", vmin=0, vmax=vmax)
        ax.set_title(f"|M0 - M90'| {title}: E = {e:.1f} DN")
        ax.set_axis_off()
    fig.colorbar(im, ax=axes, shrink=0.8, label="DN")
    fig.savefig(path, dpi=150)
    plt.close(fig)
