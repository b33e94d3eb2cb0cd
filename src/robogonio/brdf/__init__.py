"""BRDF core: coordinates, models, samples, MERL cube fills.

``FILL_METHODS`` names the ways a MERL cube is filled from samples, and ``fill_cube``
applies one.
"""

from __future__ import annotations

__all__ = ["FILL_METHODS", "fill_cube"]

#: The fills of a MERL cube from samples: name -> what it does.
FILL_METHODS = {
    "nearest": "unbiased 1-NN in the 6-D space of light and view vectors",
    "pca": "the PCA prior of measured BRDFs (Nielsen et al. 2015), held to dense samples",
    "pca-prior": "the PCA prior's reconstruction alone, not held to the samples",
}


def fill_cube(samples, method: str = "nearest", prior=None, k: int | None = None, eta=None):
    """The MERL cube (90, 90, 180, 3), 1/sr, filled from ``samples`` by ``method``
    (``FILL_METHODS``); ``pca`` and ``pca-prior`` need a ``prior`` and take ``k``
    components and the ridge weight ``eta`` (``pca``: ``robogonio.brdf.blend.fill_pca``).
    """
    if method not in FILL_METHODS:
        raise ValueError(f"fill method must be one of {sorted(FILL_METHODS)}, got {method!r}")
    if method == "nearest":
        from robogonio.brdf.nearest import fill_nearest

        return fill_nearest(samples)
    from robogonio.brdf.blend import fill_pca
    from robogonio.brdf.pca import ETA, reconstruct

    if prior is None:
        raise ValueError("the PCA fill needs a prior")
    eta = ETA if eta is None else eta
    if method == "pca-prior":
        return reconstruct(prior, samples, k=k, eta=eta)
    return fill_pca(prior, samples, k=k, eta=eta)
