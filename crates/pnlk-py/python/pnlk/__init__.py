"""pnlk: learned, correspondence-free rigid point-cloud registration (PointNetLK), with ICP.

Clouds are NumPy arrays of shape (N, 3), float32 or float64, or paths of files pnlk reads
(PLY, PCD, OFF, OBJ, STL, XYZ/CSV/TXT, NPY). Every transform is a 4×4 float64 array that
maps the SOURCE onto the TEMPLATE: ``template ≈ source @ T[:3, :3].T + T[:3, 3]``.

>>> import numpy as np, pnlk
>>> result = pnlk.register(source, template)          # PointNetLK, the built-in model
>>> moved = source @ result.transform[:3, :3].T + result.transform[:3, 3]
>>> fine = pnlk.register(source, template, refine="icp")   # then point-to-plane ICP
>>> pnlk.icp(source, template, init=result.transform).fitness

The calls are those of the ``pnlk`` command line (``pnlk register``, ``pnlk icp``) with the
same defaults, so the same inputs and seeds give the same transforms. The GIL is released
while registering; results and models pickle. ``pnlk.distributed`` registers many pairs
over a Ray cluster.
"""

from __future__ import annotations

import functools
import inspect
import os
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _pnlk
from ._pnlk import Model

__version__: str = _pnlk.__version__
__all__ = [
    "Model",
    "Registration",
    "ScanRegistration",
    "IcpResult",
    "PointData",
    "register",
    "register_many",
    "icp",
    "read",
]

#: A cloud: an (N, 3) float32/float64 array (or anything ``numpy.asarray`` makes one of),
#: or the path of a file pnlk reads.
CloudLike = Union[np.ndarray, str, "os.PathLike[str]", Sequence[Sequence[float]]]
#: A model: a :class:`Model`, the path of a model file, or ``None`` for the built-in one.
ModelLike = Union[Model, str, "os.PathLike[str]", None]

# The core's defaults (the CLI's), read from the library so the two cannot drift apart.
_D: Dict[str, Any] = _pnlk.defaults()


def _matrix(rows: Any) -> np.ndarray:
    return np.array(rows, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class Registration:
    """The result of :func:`register`.

    ``transform`` (4×4 float64) maps the source onto the template, in the clouds' units.
    ``residual`` is the feature residual ‖φ(G·source) − φ(template)‖; ``status`` says why the
    loop stopped (``converged``, ``settled``, ``max-iterations``...), or ``kept-start`` where
    the start (the identity) laid the source on the template better than the result and was
    kept (``keep_start=False`` returns the result anyway). ``confidence`` (0–1) is
    ``inlier_fraction × (1 − trimmed_distance / τ)``: the share of source points within τ
    (3× the template's neighbour spacing) of the template, and their mean distance. With
    ``refine="icp"``,
    ``transform`` is ICP's and ``stages`` holds ``{"lk": Registration, "icp": IcpResult}``;
    ``elapsed_ms`` is then the two stages' total. ``overlap`` is ``None``, or where the pair
    was aligned as a partial overlap ``{"from", "confidence", "iterations", "converged",
    "elapsed_ms"}``. ``search`` is ``None``, or where the orientation search ran ``{"won",
    "hypotheses", "hypothesis", "confidence", "elapsed_ms"}`` (``won``: the loop from the
    search's best start replaced the plain loop's result).
    """

    transform: np.ndarray
    iterations: int
    converged: bool
    status: str
    residual: float
    elapsed_ms: float
    scale: float
    confidence: float
    inlier_fraction: float
    trimmed_distance: float
    trajectory: Optional[List[np.ndarray]] = None
    stages: Optional[Dict[str, Any]] = None
    overlap: Optional[Dict[str, Any]] = None
    search: Optional[Dict[str, Any]] = None

    @classmethod
    def _from(cls, d: Dict[str, Any]) -> "Registration":
        stages = d.get("stages")
        return cls(
            **{
                **d,
                "transform": _matrix(d["transform"]),
                "trajectory": [_matrix(g) for g in d["trajectory"]] if "trajectory" in d else None,
                "stages": stages
                and {"lk": cls._from(stages["lk"]), "icp": IcpResult._from(stages["icp"])},
            }
        )


@dataclass(frozen=True, eq=False)
class ScanRegistration:
    """The result of :func:`register` or :func:`icp` with ``scan=True`` (a partial scan onto a
    whole model).

    ``transform`` maps the scan onto the model; ``passes`` counts the visibility passes,
    ``visible`` the model points the sensor sees at the estimate; ``residual`` is the last
    pass's (the feature residual, or ICP's RMSE after ``refine="icp"``, whose stages are then
    under ``stages``); ``searched`` says whether turned starts were tried (``search``).
    """

    transform: np.ndarray
    passes: int
    converged: bool
    visible: int
    residual: float
    elapsed_ms: float
    status: str
    searched: bool
    confidence: float
    inlier_fraction: float
    trimmed_distance: float
    stages: Optional[Dict[str, "ScanRegistration"]] = None

    @classmethod
    def _from(cls, d: Dict[str, Any]) -> "ScanRegistration":
        stages = d.get("stages")
        return cls(
            **{
                **d,
                "transform": _matrix(d["transform"]),
                "stages": stages and {k: cls._from(v) for k, v in stages.items()},
            }
        )


@dataclass(frozen=True, eq=False)
class IcpResult:
    """The result of :func:`icp`: ``transform`` maps the source onto the template.

    ``fitness`` is the fraction of source points with a partner within ``max_distance``
    (all of them without it), ``rmse`` (= ``residual``) their RMS distance. ``confidence``
    is :class:`Registration`'s score; ``status`` is ``kept-start`` where ``init`` scored
    better than the result and was kept.
    """

    transform: np.ndarray
    iterations: int
    converged: bool
    status: str
    residual: float
    elapsed_ms: float
    confidence: float
    inlier_fraction: float
    trimmed_distance: float
    rmse: float
    fitness: float
    method: str

    @classmethod
    def _from(cls, d: Dict[str, Any]) -> "IcpResult":
        return cls(**{**d, "transform": _matrix(d["transform"])})


@dataclass(frozen=True, eq=False)
class PointData:
    """What :func:`read` found in a file: ``points`` (N×3 float32), ``normals`` (N×3 or
    ``None``), ``faces`` (M×3 uint32 vertex indices, fan-triangulated, or ``None``)."""

    points: np.ndarray
    normals: Optional[np.ndarray]
    faces: Optional[np.ndarray]
    format: str
    encoding: str
    skipped: int


def _cloud(x: CloudLike, what: str) -> Union[bytes, str]:
    """A path as it is, or an array as the N×3 float32 bytes the Rust side takes."""
    if isinstance(x, (str, os.PathLike)):
        return os.fspath(x)
    a = np.asarray(x)
    if a.dtype not in (np.float32, np.float64):
        raise ValueError(
            f"{what}: dtype {a.dtype}; pass float32 or float64 coordinates "
            f"(for example points.astype(np.float64))"
        )
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{what}: shape {a.shape}; an (N, 3) array of points is needed")
    return np.ascontiguousarray(a, dtype="<f4").tobytes()


def _count(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{name}: {value!r}; a whole number ≥ 0 is needed")
    return int(value)


def _number(name: str, value: Any, optional: bool = False) -> Optional[float]:
    if value is None and optional:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: {value!r}; a number is needed") from None
    if np.isnan(v):
        raise ValueError(f"{name}: NaN")
    return v


@functools.lru_cache(maxsize=2)
def _builtin(name: str = "built-in") -> Model:
    return Model.builtin(name)


def _model(model: ModelLike, default: str = "built-in") -> Model:
    if model is None:
        return _builtin(default)
    if isinstance(model, Model):
        return model
    if isinstance(model, (str, os.PathLike)):
        return Model.load(os.fspath(model))
    raise TypeError(f"model: a pnlk.Model, a path or None, not {type(model).__name__}")


def _sensor(value: Any) -> list:
    sensor = np.asarray(value, dtype=np.float64).reshape(-1)
    if sensor.shape != (3,):
        raise ValueError(f"sensor: {value!r}; three coordinates (x, y, z) are needed")
    return [float(v) for v in sensor]


def _register_args(**kw: Any) -> Dict[str, Any]:
    for name in (
        "points", "seed", "max_iter", "refine_max_iter", "refine_points", "passes", "search_grid"
    ):
        kw[name] = _count(name, kw[name])
    for name in ("xtol", "delta"):
        kw[name] = _number(name, kw[name])
    kw["refine_max_distance"] = _number(
        "refine_max_distance", kw["refine_max_distance"], optional=True
    )
    kw["sensor"] = _sensor(kw["sensor"])
    for name in ("trajectory", "scan", "skip_invalid", "keep_start"):
        kw[name] = bool(kw[name])
    return kw


def register(
    source: CloudLike,
    template: CloudLike,
    *,
    model: ModelLike = None,
    points: int = _D["points"],
    max_iter: int = _D["max_iter"],
    refine: Optional[str] = None,
    seed: int = _D["seed"],
    keep_start: bool = True,
    overlap: str = _D["overlap"],
    search: str = _D["search"],
    search_grid: int = _D["search_grid"],
    xtol: float = _D["xtol"],
    delta: float = _D["delta"],
    jacobian: str = _D["jacobian"],
    lk_steps: str = _D["lk_steps"],
    lk_weights: str = _D["lk_weights"],
    lk_directions: str = _D["lk_directions"],
    lk_frames: int = _D["lk_frames"],
    trajectory: bool = False,
    refine_method: str = _D["refine_method"],
    refine_max_iter: int = _D["refine_max_iter"],
    refine_max_distance: Optional[float] = None,
    refine_points: int = _D["refine_points"],
    scan: bool = False,
    sensor: Sequence[float] = (0.0, 0.0, 0.0),
    passes: int = _D["passes"],
    visibility: str = _D["visibility"],
    skip_invalid: bool = False,
) -> Union[Registration, ScanRegistration]:
    """Registers ``source`` onto ``template`` with PointNetLK (``pnlk register``).

    Returns a :class:`Registration` whose ``transform`` (4×4 float64) maps the source onto
    the template in the clouds' own units. Both clouds are divided by one scale (the
    template's largest extent) and subsampled to ``points`` (seeded by ``seed``; 0: all) for
    the features.

    ``refine="icp"`` runs ICP (``refine_method``, at most ``refine_max_iter`` iterations,
    pairs within ``refine_max_distance``, ``refine_points`` points per cloud) from the
    PointNetLK result. ``jacobian`` is ``"auto"`` (analytic on max pooling), ``"fd"`` or
    ``"analytic"``; ``lk_steps``, ``lk_weights``, ``lk_directions`` and ``lk_frames`` are
    ``pnlk register``'s ``--lk-*`` flags.

    ``overlap`` (``"auto"``, ``"on"``, ``"off"``) is ``--overlap``: with ``"auto"``, a pair
    that fewer than 90% of the source points land on after PointNetLK is aligned as a
    partial overlap (generalized ICP, coarse to fine, from the PointNetLK result and from the
    identity); the result's ``overlap`` then describes that stage.

    ``search`` (``"auto"``, ``"full"``, ``"off"``) is ``--search``: with ``"auto"``, a pair
    that fewer than 98% of the source points land on after the plain loop (on a template
    sampled thinly in places: fewer, or farther, than its own points lie from each other) is
    searched over
    orientations (``search_grid`` rotations of a uniform grid on SO(3) and the four
    principal-axis alignments, screened in batches); the loop from the best start replaces
    the plain one where it lays the source better. The result's ``search`` describes it.

    ``scan=True``: ``source`` is a partial scan in the sensor's frame (the sensor at
    ``sensor``), ``template`` a model of the whole object (a mesh file is sampled densely);
    each of at most ``passes`` passes takes the model's part the sensor sees and moves the
    scan one step toward it (with ``search``, turned starts where the passes fail);
    ``visibility`` is ``--visibility``: ``"surface"`` (the surface facing the sensor, what a
    real scan holds) or ``"mean-depth"`` (the paper's model, for scans cut that way). The
    default model is then the built-in partial-view one (``Model.builtin("partial")``).
    With ``refine="icp"`` ICP passes run from the result and, as :func:`icp` with
    ``scan=True`` and ``search``, from the start; the one that lays the scan best is kept.
    Returns a :class:`ScanRegistration`.

    Raises ``ValueError`` for a bad array or setting (wrong shape or dtype, NaN, too few
    points, a degenerate cloud) and ``OSError`` for a file that cannot be read.

    >>> r = pnlk.register(source, template, refine="icp")
    >>> r.transform, r.stages["lk"].iterations, r.stages["icp"].fitness
    """
    args = _register_args(
        **{k: v for k, v in locals().items() if k not in ("source", "template", "model")}
    )
    what = ("scan", "model") if scan else ("source", "template")
    d = _pnlk.register(
        _cloud(source, what[0]), _cloud(template, what[1]),
        _model(model, "partial" if scan else "built-in"), args
    )
    return ScanRegistration._from(d) if scan else Registration._from(d)


def register_many(
    pairs: Sequence[Tuple[CloudLike, CloudLike]], *, model: ModelLike = None, **options: Any
) -> List[Registration]:
    """Registers many ``(source, template)`` pairs in one call, with :func:`register`'s keyword
    arguments (but ``scan``): their features are computed in shared batches, and each pair's
    result equals :func:`register`'s for it alone.

    >>> results = pnlk.register_many([(s1, t1), (s2, t2)], refine="icp")
    """
    args = _register_options(**options)
    if args["scan"]:
        raise ValueError("register_many does not take scan=True: register each scan with register()")
    clouds = []
    for i, pair in enumerate(pairs):
        try:
            s, t = pair
        except (TypeError, ValueError):
            raise ValueError(f"pair {i}: a (source, template) pair is needed") from None
        clouds.append((_cloud(s, f"pair {i}: source"), _cloud(t, f"pair {i}: template")))
    return [Registration._from(d) for d in _pnlk.register_many(clouds, _model(model), args)]


def _register_options(**options: Any) -> Dict[str, Any]:
    """:func:`register`'s keyword arguments (but ``model``), checked, with the defaults filled
    in: a ``TypeError`` names one it does not take, a ``ValueError`` a bad value."""
    bound = inspect.signature(register).bind(None, None, **options)
    bound.apply_defaults()
    kw = dict(bound.arguments)
    for name in ("source", "template", "model"):
        kw.pop(name)
    return _register_args(**kw)


def icp(
    source: CloudLike,
    template: CloudLike,
    *,
    method: str = "point-to-plane",
    init: Any = None,
    max_distance: Optional[float] = None,
    max_iter: int = _D["icp_max_iter"],
    trim: float = _D["icp_trim"],
    tolerance: float = _D["icp_tolerance"],
    brute_force: bool = False,
    skip_invalid: bool = False,
    scan: bool = False,
    sensor: Sequence[float] = (0.0, 0.0, 0.0),
    passes: int = _D["passes"],
    points: int = _D["scan_points"],
    visibility: str = _D["visibility"],
    search: str = "off",
    keep_start: bool = True,
) -> Union[IcpResult, ScanRegistration]:
    """Registers ``source`` onto ``template`` with ICP (``pnlk icp``), from ``init``.

    ``method``: ``"point-to-plane"`` (template normals, estimated by PCA over 20 neighbours
    when a file has none), ``"point-to-point"`` (Besl–McKay) or ``"gicp"``. ``init``: a 4×4
    rigid transform (source → template) or a result whose ``transform`` to start from;
    default the identity. ``max_distance`` ignores pairs farther apart (the clouds' units),
    ``trim`` drops that fraction of the worst pairs every iteration (0–0.9).

    ``scan=True`` is ``pnlk icp --scan``: ``source`` a partial scan in the sensor's frame
    (the sensor at ``sensor``), ``template`` a model of the whole object (a mesh file is
    sampled densely); each of at most ``passes`` visibility passes (``points`` per pass,
    ``visibility`` as in :func:`register`) runs up to ``min(max_iter, 5)`` iterations, and
    ``search="auto"`` (or ``"full"``) adds turned starts where the passes from the start
    leave the scan off the model (the default ``"off"``: the paper's local ICP). Partial
    overlap wants ``trim`` (0.2). Returns a :class:`ScanRegistration`.

    >>> r = pnlk.icp(source, template, init=pnlk.register(source, template))
    >>> r.transform, r.fitness, r.rmse
    """
    if init is not None:
        m = np.asarray(getattr(init, "transform", init), dtype=np.float64)
        if m.shape != (4, 4):
            raise ValueError(f"init: shape {m.shape}; a 4×4 transform is needed")
        init = m.tolist()
    args = {
        "method": method,
        "init": init,
        "max_distance": _number("max_distance", max_distance, optional=True),
        "max_iter": _count("max_iter", max_iter),
        "trim": _number("trim", trim),
        "tolerance": _number("tolerance", tolerance),
        "brute_force": bool(brute_force),
        "skip_invalid": bool(skip_invalid),
        "scan": bool(scan),
        "sensor": _sensor(sensor),
        "passes": _count("passes", passes),
        "points": _count("points", points),
        "visibility": visibility,
        "search": search,
        "keep_start": bool(keep_start),
    }
    what = ("scan", "model") if scan else ("source", "template")
    d = _pnlk.icp(_cloud(source, what[0]), _cloud(template, what[1]), args)
    return ScanRegistration._from(d) if scan else IcpResult._from(d)


def read(path: Union[str, "os.PathLike[str]"], *, skip_invalid: bool = False) -> PointData:
    """Reads a point cloud or mesh file with pnlk's readers (PLY, PCD, OFF, OBJ, STL,
    XYZ/CSV/TXT, NPY). ``skip_invalid`` drops points with NaN or infinite coordinates
    (organised scans mark missing returns that way) instead of raising ``OSError``.

    >>> data = pnlk.read("bunny.ply")
    >>> data.points.shape, data.faces is None
    """
    d = _pnlk.read(os.fspath(path), skip_invalid)

    def rows(b: Optional[bytes], dtype: str) -> Optional[np.ndarray]:
        return None if b is None else np.frombuffer(b, dtype=dtype).reshape(-1, 3).copy()

    return PointData(
        points=rows(d["points"], "<f4"),
        normals=rows(d["normals"], "<f4"),
        faces=rows(d["faces"], "<u4"),
        format=d["format"],
        encoding=d["encoding"],
        skipped=d["skipped"],
    )
