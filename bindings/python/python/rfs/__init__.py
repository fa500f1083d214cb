"""rfs: random finite set estimation and control of swarms, from Python.

A thin layer over the Rust library of rfs-swarm: the same filters, distances and runs as the
``supervisor`` command line, with the same results bit for bit and the same error messages.

- :class:`GmPhd` and :class:`Lmb`: the GM-PHD and the labeled (LMB) filter, stepped scan by scan.
- :class:`Mixture`: a Gaussian mixture whose arrays are read-only views of its memory.
- :func:`distance`: the paper's Cauchy-Schwarz, L2^2 and L2^2 + quadratic distances, with gradient
  and Hessian blocks.
- :func:`ospa`, :func:`gospa`: multi-target errors at any set size.
- :func:`run`, :func:`read_run`: a closed-loop scenario run in this process, and its tables.
- :func:`simulate`: a scenario's simulated scans and truth.

Scenarios are the TOML files of ``config/`` (a path), or a dict of the same tables.
"""

from __future__ import annotations

import json
import os
from typing import Any, Dict, Iterable, Mapping, Optional, Sequence, Union

import numpy as np

from ._native import (  # noqa: F401  (re-exported)
    Distance,
    Mixture,
    RfsError,
    check_scenario,
    gospa,
    ospa,
    simulate,
)
from . import _native

try:
    from importlib.metadata import version as _version

    __version__ = _version("rfs-swarm")
except Exception:  # pragma: no cover - not installed as a distribution
    __version__ = "unknown"

__all__ = [
    "Distance",
    "GmPhd",
    "Lmb",
    "Mixture",
    "RfsError",
    "check_scenario",
    "distance",
    "gospa",
    "linear_model",
    "ospa",
    "read_run",
    "run",
    "simulate",
]

Scenario = Union[str, "os.PathLike[str]", Mapping[str, Any]]


def linear_model(
    transition: Any, positions: Sequence[int], control: Any = None
) -> Dict[str, Any]:
    """A ``[model] kind = "linear"`` table from matrices: the discrete transition ``F`` (nx, nx),
    the measured state indices ``positions`` and, optionally, the control matrix ``B`` (nx, nu)."""
    model: Dict[str, Any] = {
        "kind": "linear",
        "transition": np.asarray(transition, dtype=float).tolist(),
        "positions": [int(p) for p in positions],
    }
    if control is not None:
        model["control"] = np.asarray(control, dtype=float).tolist()
    return model


def _filter_scenario(
    model: Union[str, Mapping[str, Any]],
    sensor: Mapping[str, Any],
    filter_params: Mapping[str, Any],
    dt: float,
    kind: str,
    prior: Optional[Mixture],
    seed: int,
) -> Dict[str, Any]:
    if isinstance(model, str):
        model = {"kind": model}
    table: Dict[str, Any] = {
        "dt": float(dt),
        "seed": int(seed),
        "model": dict(model),
        "sensor": dict(sensor),
        "filter": {**dict(filter_params), "kind": kind},
    }
    if prior is not None:
        table["initial"] = {
            "components": [
                {"weight": float(w), "mean": m.tolist(), "cov": p.tolist()}
                for w, m, p in zip(prior.weights, prior.means, prior.covs)
            ]
        }
    return table


class _Tracker:
    """What :class:`GmPhd` and :class:`Lmb` share: a scenario's filter stepped scan by scan."""

    _kind = "phd"

    def __init__(
        self,
        model: Union[str, Mapping[str, Any]],
        sensor: Mapping[str, Any],
        filter_params: Optional[Mapping[str, Any]] = None,
        dt: float = 1.0,
        prior: Optional[Mixture] = None,
        seed: int = 0,
    ) -> None:
        table = _filter_scenario(
            model, sensor, filter_params or {}, dt, self._kind, prior, seed
        )
        self._native = _native.Filter(table)

    @classmethod
    def from_scenario(cls, scenario: Scenario, overrides: Iterable[str] = ()) -> "_Tracker":
        """The filter of a scenario file or dict (its ``[model]``, ``[sensor]``, ``[filter]``;
        ``[initial]`` is the prior), of this class's kind (``GmPhd``: the GM-PHD, ``Lmb``: the
        labeled filter) whatever the scenario's ``filter.kind``."""
        self = cls.__new__(cls)
        overrides = [f"filter.kind={cls._kind}", *overrides]
        self._native = _native.Filter(_scenario_arg(scenario), overrides)
        return self

    def step(self, z: Any, dt: Optional[float] = None) -> np.ndarray:
        """One scan ``z`` (m, nz), ``dt`` seconds after the previous one (default the model's
        step; a whole number of steps). Returns the estimates (n, nx)."""
        z = np.asarray(z, dtype=np.float64)
        if z.size == 0:
            z = z.reshape(0, self._native.nz)
        return self._native.step(z, dt)

    def estimates(self) -> np.ndarray:
        """The last step's state estimates, (n, nx)."""
        return self._native.estimates()

    def cardinality(self) -> float:
        """The expected number of targets."""
        return self._native.cardinality()

    def components(self) -> Mixture:
        """The posterior intensity (read-only views of one copy of it)."""
        return self._native.components()

    @property
    def steps(self) -> int:
        """Scans processed."""
        return self._native.steps


class GmPhd(_Tracker):
    """The Gaussian-mixture PHD filter (Vo & Ma 2006).

    ``model``: a model name (``"constant_velocity"``, ``"double_integrator"``) or a ``[model]``
    table (``{"kind": "clohessy_wiltshire", "mean_motion": n}``, :func:`linear_model`).
    ``sensor``: the ``[sensor]`` table (``p_detect``, ``noise``, ``clutter_rate``,
    ``clutter_box``...). ``filter_params``: the ``[filter]`` table (``p_survive``,
    ``process_noise``, ``births``, ``prune_threshold``, ``merge_threshold``, ``max_components``,
    ``gate``...). Keys and defaults are those of the scenario files (``config/README.md``).
    """

    _kind = "phd"


class Lmb(_Tracker):
    """The labeled multi-Bernoulli filter: the GM-PHD's parameters plus ``existence_prune``,
    ``track_components``, ``hypotheses``, ``gibbs_sweeps``; estimates carry track labels."""

    _kind = "lmb"

    def labels(self) -> np.ndarray:
        """The last step's track labels (n, 2): ``[birth step, index]``, aligned with the
        estimates."""
        return self._native.labels()

    def existence(self) -> np.ndarray:
        """The last step's existence probability of each estimate."""
        return self._native.existence()


def distance(
    kind: str,
    f: Mixture,
    g: Mixture,
    *,
    self_weight: float = 1.0,
    cross_weight: Optional[float] = None,
    alpha: float = 0.0,
    include_desired_self: bool = True,
) -> Distance:
    """The distance ``kind`` (``"cs"``, ``"l2"``, ``"l2q"``) from the mixture ``f`` to the desired
    ``g``, with ``.value``, ``.gradient`` (J, d) and ``.hessian_blocks`` (J, d, d) with respect to
    ``f``'s means."""
    return _native.distance(
        kind, f, g, self_weight, cross_weight, alpha, include_desired_self
    )


def _scenario_arg(scenario: Scenario) -> Any:
    if isinstance(scenario, Mapping):
        return dict(scenario)
    return os.fspath(scenario)


def run(
    scenario: Scenario,
    out: Union[str, "os.PathLike[str]"],
    overrides: Iterable[str] = (),
) -> Dict[str, Any]:
    """Runs a closed-loop scenario (a path or a dict) in this process into the run directory
    ``out``, as ``supervisor run --in-process`` (the same digest); returns ``summary.json`` as a
    dict. ``overrides`` are ``"key=value"`` strings, as ``--set``. Ctrl-C stops the run."""
    return _native.run(_scenario_arg(scenario), os.fspath(out), list(overrides))


def read_run(directory: Union[str, "os.PathLike[str]"]) -> Dict[str, Any]:
    """A run directory's tables (``ticks``, ``agents``, ``estimates``, ``targets``, ``timing``)
    as pandas DataFrames, and ``summary`` as a dict."""
    try:
        import pandas as pd
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(
            "rfs.read_run needs pandas: pip install pandas (or rfs-swarm[pandas])"
        ) from e
    directory = os.fspath(directory)
    summary_path = os.path.join(directory, "summary.json")
    if not os.path.isfile(summary_path):
        raise RfsError(f"{directory}: not a run directory (no summary.json)")
    with open(summary_path, encoding="utf-8") as fh:
        out: Dict[str, Any] = {"summary": json.load(fh)}
    for name in sorted(os.listdir(directory)):
        stem, ext = os.path.splitext(name)
        path = os.path.join(directory, name)
        if ext == ".csv":
            out[stem] = pd.read_csv(path)
        elif ext == ".parquet":
            out[stem] = pd.read_parquet(path)
    return out
