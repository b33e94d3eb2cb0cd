"""BRDF core: coordinates, models, samples, MERL cube fills.

``FILL_METHODS`` is the registry of the ways a MERL cube is filled from samples: name ->
``FillMethod`` (its function, whether it needs a PCA prior, its parameters with their
defaults, its description). ``fill_cube`` applies one by name. The command line's
``fill --method`` choices and parameters, the demo's fills, their scores, the report and
its notices all loop over the registry: a new fill is its module and one
``register_fill`` call.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from robogonio.registry import Registry

__all__ = [
    "FILL_METHODS",
    "FillMethod",
    "FillParameter",
    "check_fill_channels",
    "fill_arguments",
    "fill_cube",
    "fill_method",
    "fill_parameters",
    "register_fill",
]


@dataclass(frozen=True)
class FillParameter:
    """A parameter of a fill: its type, default (None: the method's own choice) and help."""

    type: type
    default: object
    help: str


@dataclass(frozen=True)
class FillMethod:
    """One way of filling a MERL cube (90, 90, 180, 3), 1/sr, from samples.

    ``fill(samples, prior, **parameters)`` makes the cube; ``label`` names it in tables,
    plots and sentences ("the PCA fill"); ``in_demo``: the demo runs, scores and shows it.
    """

    name: str
    label: str
    doc: str
    fill: Callable
    needs_prior: bool = False
    parameters: Mapping[str, FillParameter] = field(default_factory=dict)
    in_demo: bool = True


#: The fills of a MERL cube from samples, by name (``register_fill``).
FILL_METHODS: Registry = Registry("fill method")


def register_fill(method: FillMethod) -> FillMethod:
    """Add ``method`` to ``FILL_METHODS`` (a name taken twice is refused)."""
    return FILL_METHODS.register(method)


def fill_method(name: str) -> FillMethod:
    """The registered fill of this name, or a ValueError listing the names."""
    return FILL_METHODS.lookup(name)


def fill_parameters() -> dict[str, tuple[FillParameter, list[str]]]:
    """Every registered fill's parameters: name -> (the parameter, the fills that take it)."""
    out: dict[str, tuple[FillParameter, list[str]]] = {}
    for m in FILL_METHODS.values():
        for k, p in m.parameters.items():
            out.setdefault(k, (p, []))[1].append(m.name)
    return out


def fill_arguments(method: str, **parameters) -> dict:
    """The keywords ``method``'s function is called with: its defaults, overridden by the
    parameters given that are not None; one it does not take is refused.
    """
    m = fill_method(method)
    given = {k: v for k, v in parameters.items() if v is not None}
    foreign = sorted(set(given) - set(m.parameters))
    if foreign:
        takes = ", ".join(m.parameters) or "no parameters"
        raise ValueError(f"the {m.label} fill takes {takes}, not {', '.join(foreign)}")
    return {**{k: p.default for k, p in m.parameters.items()}, **given}


def check_fill_channels(method: str, channels) -> None:
    """Refuse channels a fill cannot take (a fill with a prior takes R, G, B), saying what
    those samples get instead: before any work (loading a prior, say).
    """
    m = fill_method(method)
    if m.needs_prior and not channels.is_rgb:
        names = ", ".join(channels.label(c) for c in range(len(channels)))
        raise ValueError(
            f"the {m.label} fill's prior is of RGB measurements (MERL): samples of the "
            f"channels {names} are filled channel by channel with the nearest fill"
        )


def fill_cube(samples, method: str = "nearest", prior=None, **parameters):
    """The MERL cube (90, 90, 180, c), 1/sr, filled from ``samples`` by ``method``
    (a name in ``FILL_METHODS``), with ``prior`` where it needs one and its parameters
    (``fill_arguments``); ``c`` the samples' channels (a method with a prior takes RGB).
    """
    m = fill_method(method)
    kw = fill_arguments(method, **parameters)
    check_fill_channels(method, samples.channels)
    if m.needs_prior and prior is None:
        raise ValueError(f"the {m.label} fill needs a PCA prior")
    return m.fill(samples, prior, **kw)


def _nearest(samples, prior):
    from robogonio.brdf.nearest import fill_nearest

    return fill_nearest(samples)


def _pca(samples, prior, k, eta):
    from robogonio.brdf.blend import fill_pca

    return fill_pca(prior, samples, k=k, eta=eta)


def _pca_prior(samples, prior, k, eta):
    from robogonio.brdf.pca import reconstruct

    return reconstruct(prior, samples, k=k, eta=eta)


def _pca_parameters() -> dict[str, FillParameter]:
    from robogonio.brdf.pca import ETA

    return {
        "k": FillParameter(int, None, "the prior's components used, all when not given"),
        "eta": FillParameter(float, ETA, "ridge regularisation: the prior's weight"),
    }


register_fill(
    FillMethod(
        "nearest", "nearest", "unbiased 1-NN in the 6-D space of light and view vectors", _nearest
    )
)
register_fill(
    FillMethod(
        "pca",
        "PCA",
        "the PCA prior of measured BRDFs (Nielsen et al. 2015), held to dense samples",
        _pca,
        needs_prior=True,
        parameters=_pca_parameters(),
    )
)
register_fill(
    FillMethod(
        "pca-prior",
        "PCA prior",
        "the PCA prior's reconstruction alone, not held to the samples",
        _pca_prior,
        needs_prior=True,
        parameters=_pca_parameters(),
        in_demo=False,
    )
)
