"""An interactive BRDF viewer for the report: one self-contained HTML section, no network.

Sliders choose the light's elevation ``theta_i`` and the view plane's azimuth from the plane
of incidence (0: in the plane, 90: across it). Shown for that choice:

- a polar plot of the BRDF along the view plane (view elevation -90 to 90 deg, log scale),
  one curve per cube and channel, the samples within ``SAMPLE_TOL_DEG`` of the light's
  elevation and of the plane as points;
- the sphere lit from that elevation, rendered from each cube (``robogonio.render.shading``);
- per cube, the (theta_h, theta_d) image of BRDF Explorer (theta_h across, theta_d down, 0
  to 90 deg each; log scale, R, G and B as the image's channels, black below the horizon) at
  the difference azimuth a third slider chooses (``PHI_D_DEG``).

Everything is computed here and embedded as JSON and PNG data; the page draws on canvases
with plain JavaScript. A URL fragment ``#ti=30&phi=90`` sets the sliders at load, so that a
headless browser can show a chosen view.
"""

from __future__ import annotations

import base64
import json

import numpy as np

__all__ = ["PHI_D_DEG", "THETA_I_DEG", "VIEW_AZIMUTH_DEG", "viewer_section"]

#: The light elevations and the view planes' azimuths offered, deg.
THETA_I_DEG = tuple(range(0, 90, 5))
VIEW_AZIMUTH_DEG = (0, 15, 30, 45, 60, 75, 90)
#: A sample is drawn on a view when its light elevation and its view plane are this close.
SAMPLE_TOL_DEG = 3.0
#: Points along a view plane, view elevation -89 to 89 deg.
VIEWS = np.arange(-89.0, 90.0, 2.0)
SPHERE_PX = 72
#: The (theta_h, theta_d) images' difference azimuths, deg, and their cells per axis.
PHI_D_DEG = (0, 30, 60, 90)
HALF_DIFF_PX = 90
#: The images' log scale: white at this percentile of all cubes' cells (a sharp highlight's
#: few cells saturate), black this many decades below.
TOP_PERCENTILE, DECADES = 99.0, 4.0


def _unit(theta, phi):
    st = np.sin(theta)
    return np.stack([st * np.cos(phi), st * np.sin(phi), np.cos(theta)], -1)


def _slices(brdf) -> list:
    """Per light elevation and view azimuth, the BRDF (3 channels) along the view plane."""
    out = []
    for ti in THETA_I_DEG:
        wi = _unit(np.radians(ti), np.pi)  # the light on the -x side of the plane
        row = []
        for va in VIEW_AZIMUTH_DEG:
            phi = np.where(VIEWS >= 0, np.radians(va), np.radians(va) + np.pi)
            wo = _unit(np.radians(np.abs(VIEWS)), phi)
            f = np.asarray(brdf(np.broadcast_to(wi, wo.shape), wo), float)
            row.append(np.round(np.nan_to_num(f, nan=0.0), 6).T.tolist())
        out.append(row)
    return out


def _png(rgb8) -> str:
    import cv2

    _, buf = cv2.imencode(".png", np.ascontiguousarray(rgb8[..., ::-1]))
    return "data:image/png;base64," + base64.b64encode(buf.tobytes()).decode()


def _spheres(brdf) -> list:
    """The sphere lit from each light elevation (the light in the image's left), PNG data."""
    from robogonio.render.shading import render, tonemap

    imgs = [render(brdf, "sphere", SPHERE_PX, "point",
                   light_dir=(-np.sin(np.radians(t)), 0.0, np.cos(np.radians(t))))
            for t in THETA_I_DEG]  # fmt: skip
    lit = np.concatenate([i[i.max(axis=-1) > 0] for i in imgs])
    white = float(np.percentile(lit, 99)) if len(lit) else 1.0
    return [_png(tonemap(i, white)) for i in imgs]


def _half_diff(brdf) -> np.ndarray:
    """The BRDF (len(PHI_D_DEG), HALF_DIFF_PX, HALF_DIFF_PX, 3) over theta_d (rows) and
    theta_h (columns), cells' centres, NaN below the horizon.
    """
    from robogonio.brdf.coords import in_out_from_half_diff

    t = (np.arange(HALF_DIFF_PX) + 0.5) * (np.pi / 2) / HALF_DIFF_PX
    td, th = np.meshgrid(t, t, indexing="ij")
    out = []
    for pd in PHI_D_DEG:
        wi, wo = in_out_from_half_diff(th, 0.0, td, np.radians(pd))
        wi, wo = wi.reshape(-1, 3), wo.reshape(-1, 3)
        up = (wi[:, 2] > 0) & (wo[:, 2] > 0)
        f = np.full((len(wi), 3), np.nan)
        f[up] = np.asarray(brdf(wi[up], wo[up]), float)
        out.append(f.reshape(HALF_DIFF_PX, HALF_DIFF_PX, 3))
    return np.asarray(out)


def _half_diff_pngs(images: list) -> list:
    """The images of ``_half_diff`` of every cube as PNG data, on one log scale
    (``TOP_PERCENTILE``, ``DECADES``).
    """
    logs = [np.log10(np.clip(np.nan_to_num(i, nan=0.0), 1e-12, None)) for i in images]
    finite = np.concatenate([lg[np.isfinite(i)] for lg, i in zip(logs, images, strict=True)])
    hi = float(np.percentile(finite, TOP_PERCENTILE)) if len(finite) else 0.0
    pngs = []
    for lg, i in zip(logs, images, strict=True):
        v = np.clip((lg - (hi - DECADES)) / DECADES, 0, 1)
        v[~np.isfinite(i)] = 0
        pngs.append([_png((v[k] * 255 + 0.5).astype(np.uint8)) for k in range(len(v))])
    return pngs


def _sample_points(samples) -> list:
    """The samples as (theta_i, view azimuth from the incidence plane, signed view
    elevation, R, G, B), deg and 1/sr, the valid ones.
    """
    if samples is None:
        return []
    wi, wo = np.asarray(samples.wi, float), np.asarray(samples.wo, float)
    ti = np.degrees(np.arccos(np.clip(wi[:, 2], -1, 1)))
    to = np.degrees(np.arccos(np.clip(wo[:, 2], -1, 1)))
    rel = np.degrees(np.arctan2(wo[:, 1], wo[:, 0]) - np.arctan2(wi[:, 1], wi[:, 0]))
    rel = np.mod(rel + 180.0, 360.0)  # 0: the forward side of the incidence plane
    side = np.where(rel <= 90, 1.0, np.where(rel >= 270, 1.0, -1.0))
    az = np.where(rel <= 90, rel, np.where(rel >= 270, 360 - rel, np.abs(180 - rel)))
    ok = samples.valid.all(axis=1)
    v = np.where(samples.valid, samples.values, np.nan)
    rows = np.column_stack([ti, az, side * to, v])[ok]
    return np.round(rows, 5).tolist()


_JS = r"""
(function(){
const D = JSON.parse(document.getElementById('bv-data').textContent);
const ti = document.getElementById('bv-ti'), va = document.getElementById('bv-va');
const pd = document.getElementById('bv-pd');
const h = new URLSearchParams(location.hash.slice(1));
if (h.has('ti')) ti.value = D.theta_i.indexOf(+h.get('ti'));
if (h.has('phi')) va.value = D.view_azimuth.indexOf(+h.get('phi'));
if (h.has('phid')) pd.value = D.phi_d.indexOf(+h.get('phid'));
const cols = ['#d62728', '#2ca02c', '#1f77b4'];
const dash = [[], [6, 4], [2, 3], [8, 3, 2, 3], [14, 4], [1, 5]];
function draw(){
  const i = +ti.value, j = +va.value, t = D.theta_i[i], a = D.view_azimuth[j];
  document.getElementById('bv-label').textContent =
    'light elevation ' + t + ' deg; view plane at ' + a + ' deg from the plane of incidence';
  const c = document.getElementById('bv-polar'), g = c.getContext('2d');
  const W = c.width, H = c.height, cx = W / 2, cy = H - 20, R = H - 40;
  g.clearRect(0, 0, W, H); g.strokeStyle = '#ccc'; g.fillStyle = '#555'; g.font = '11px sans-serif';
  let lo = Infinity, hi = -Infinity;
  D.cubes.forEach(k => k.slices[i][j].forEach(ch => ch.forEach(v => {
    if (v > 0) { lo = Math.min(lo, Math.log10(v)); hi = Math.max(hi, Math.log10(v)); }})));
  if (!isFinite(lo)) { lo = -3; hi = 0; }
  lo = Math.max(lo, hi - 4);
  const rad = v => v > 0 ? Math.max(0, (Math.log10(v) - lo) / (hi - lo + 1e-9)) * R : 0;
  for (let k = 0; k <= 4; k++) {
    g.beginPath(); g.arc(cx, cy, R * k / 4, Math.PI, 2 * Math.PI); g.stroke();
    g.fillText((lo + (hi - lo) * k / 4).toFixed(1), cx + 3, cy - R * k / 4 - 2);
  }
  const pt = (e, r) => [cx + r * Math.sin(e * Math.PI / 180), cy - r * Math.cos(e * Math.PI / 180)];
  D.cubes.forEach((k, n) => k.slices[i][j].forEach((ch, c3) => {
    g.strokeStyle = cols[c3]; g.setLineDash(dash[n % dash.length]); g.beginPath();
    D.views.forEach((e, m) => {
      const p = pt(e, rad(ch[m])); m ? g.lineTo(p[0], p[1]) : g.moveTo(p[0], p[1]);
    });
    g.stroke(); }));
  g.setLineDash([]);
  D.samples.forEach(s => { if (Math.abs(s[0] - t) > D.tol || Math.abs(s[1] - a) > D.tol) return;
    for (let c3 = 0; c3 < 3; c3++) { const p = pt(s[2], rad(s[3 + c3])); g.fillStyle = cols[c3];
      g.beginPath(); g.arc(p[0], p[1], 2.5, 0, 2 * Math.PI); g.fill(); } });
  const li = pt(-t, R + 8);
  g.fillStyle = '#e6a100'; g.beginPath(); g.arc(li[0], li[1], 5, 0, 2 * Math.PI); g.fill();
  D.cubes.forEach((k, n) => { document.getElementById('bv-sphere-' + n).src = k.spheres[i];
    document.getElementById('bv-hd-' + n).src = k.half_diff[+pd.value]; });
  document.getElementById('bv-pd-label').textContent =
    'phi_d ' + D.phi_d[+pd.value] + ' deg';
}
[ti, va, pd].forEach(e => e.addEventListener('input', draw)); draw();
})();
"""


def viewer_section(cubes: dict, samples=None) -> str:
    """The viewer's HTML (a heading, sliders, canvases and script) of ``cubes`` (name ->
    BRDF callable or cube (90, 90, 180, 3)) and, optionally, their samples.
    """
    from robogonio.brdf.merl import MerlBRDF

    entries, images = [], []
    for name, c in cubes.items():
        brdf = MerlBRDF(np.asarray(c)) if isinstance(c, np.ndarray) else c
        entries.append({"name": name, "slices": _slices(brdf), "spheres": _spheres(brdf)})
        images.append(_half_diff(brdf))
    for e, pngs in zip(entries, _half_diff_pngs(images), strict=True):
        e["half_diff"] = pngs
    data = {"theta_i": list(THETA_I_DEG), "view_azimuth": list(VIEW_AZIMUTH_DEG),
            "phi_d": list(PHI_D_DEG),
            "views": VIEWS.tolist(), "tol": SAMPLE_TOL_DEG, "cubes": entries,
            "samples": _sample_points(samples)}  # fmt: skip
    styles = ("solid", "dashed", "dotted", "dash-dot", "long dashes", "sparse dots")
    legend = "; ".join(f"{e['name']}: {s}" for e, s in zip(entries, styles, strict=False))
    spheres = "".join(f"<figure><img id='bv-sphere-{n}' alt='{e['name']}' width='{SPHERE_PX}'>"
                      f"<figcaption>{e['name']}</figcaption></figure>"
                      for n, e in enumerate(entries))  # fmt: skip
    half = "".join(f"<figure><img id='bv-hd-{n}' alt='{e['name']}' width='{2 * HALF_DIFF_PX}' "
                   f"style='image-rendering:pixelated'><figcaption>{e['name']}</figcaption>"
                   "</figure>" for n, e in enumerate(entries))  # fmt: skip
    payload = json.dumps(data).replace("</", "<\\/")
    return "\n".join([
        "<h2>BRDF viewer</h2>",
        "<p>The BRDF along a view plane (log scale, R / G / B in red, green and blue; the "
        f"light is the orange dot). Curves: {legend}; dots: the samples within "
        f"{SAMPLE_TOL_DEG:g} deg of that light and plane.</p>",
        f"<label>light elevation <input id='bv-ti' type='range' min='0' "
        f"max='{len(THETA_I_DEG) - 1}' value='6'></label> ",
        f"<label>view plane azimuth <input id='bv-va' type='range' min='0' "
        f"max='{len(VIEW_AZIMUTH_DEG) - 1}' value='0'></label>",
        "<p id='bv-label'></p>",
        "<div style='display:flex;flex-wrap:wrap;gap:1em;align-items:flex-start'>",
        "<canvas id='bv-polar' width='480' height='280'></canvas>",
        spheres, "</div>",
        "<p>The (theta_h, theta_d) image of each (theta_h from 0 at the left to 90 deg, theta_d "
        f"from 0 at the top to 90 deg; log scale over {DECADES:g} decades, the channels as the "
        "image's; black: below the horizon).</p>",
        f"<label>difference azimuth <input id='bv-pd' type='range' min='0' "
        f"max='{len(PHI_D_DEG) - 1}' value='{len(PHI_D_DEG) - 1}'></label> "
        "<span id='bv-pd-label'></span>",
        f"<div style='display:flex;flex-wrap:wrap;gap:1em'>{half}</div>",
        f"<script type='application/json' id='bv-data'>{payload}</script>",
        f"<script>{_JS}</script>",
    ])  # fmt: skip
