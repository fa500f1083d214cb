"""Type stubs of rfs's native module (the Rust layer over the rfs library)."""

from os import PathLike
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union, overload, Literal

import numpy as np
import numpy.typing as npt

_Scenario = Union[str, PathLike, Mapping[str, Any]]
_Points = npt.ArrayLike

class RfsError(ValueError):
    """An error of rfs: a bad scenario, argument or file, with the message the command line gives."""

class Mixture:
    """A Gaussian mixture intensity; its arrays are read-only views of its own memory."""

    def __init__(
        self,
        weights: npt.NDArray[np.float64],
        means: npt.NDArray[np.float64],
        covs: npt.NDArray[np.float64],
    ) -> None: ...
    @property
    def weights(self) -> npt.NDArray[np.float64]:
        """The component weights, (J,)."""
    @property
    def means(self) -> npt.NDArray[np.float64]:
        """The component means, (J, d)."""
    @property
    def covs(self) -> npt.NDArray[np.float64]:
        """The component covariances, (J, d, d)."""
    @property
    def dim(self) -> int:
        """The state dimension d."""
    def total_weight(self) -> float:
        """The sum of the weights: the expected number of targets."""
    def intensity(self, x: npt.NDArray[np.float64]) -> float:
        """The intensity at x, (d,)."""
    def __len__(self) -> int: ...

class Filter:
    """A scenario's GM-PHD or labeled filter, stepped scan by scan."""

    def __init__(self, scenario_or_path: _Scenario, overrides: Sequence[str] = ...) -> None: ...
    def step(
        self, z: npt.NDArray[np.float64], dt: Optional[float] = None
    ) -> npt.NDArray[np.float64]:
        """One scan (m, nz), dt seconds after the previous one; returns the estimates (n, nx)."""
    def estimates(self) -> npt.NDArray[np.float64]: ...
    def labels(self) -> Optional[npt.NDArray[np.uint64]]: ...
    def existence(self) -> Optional[npt.NDArray[np.float64]]: ...
    def cardinality(self) -> float: ...
    def components(self) -> Mixture: ...
    @property
    def labeled(self) -> bool: ...
    @property
    def steps(self) -> int: ...
    @property
    def nx(self) -> int: ...
    @property
    def nz(self) -> int: ...

class Distance:
    """A distance between two mixtures and its derivatives with respect to the first's means."""

    @property
    def value(self) -> float: ...
    @property
    def gradient(self) -> npt.NDArray[np.float64]:
        """(J, d)."""
    @property
    def hessian_blocks(self) -> npt.NDArray[np.float64]:
        """(J, d, d)."""

def distance(
    kind: str,
    f: Mixture,
    g: Mixture,
    self_weight: float = 1.0,
    cross_weight: Optional[float] = None,
    alpha: float = 0.0,
    include_desired_self: bool = True,
) -> Distance: ...
@overload
def ospa(x: _Points, y: _Points, c: float, p: float = 1.0, parts: Literal[False] = False) -> float: ...
@overload
def ospa(x: _Points, y: _Points, c: float, p: float = 1.0, *, parts: Literal[True]) -> Dict[str, float]: ...
@overload
def gospa(x: _Points, y: _Points, c: float, p: float = 1.0, parts: Literal[False] = False) -> float: ...
@overload
def gospa(x: _Points, y: _Points, c: float, p: float = 1.0, *, parts: Literal[True]) -> Dict[str, float]: ...
def run(scenario_or_path: _Scenario, out: Union[str, PathLike], overrides: Sequence[str] = ...) -> Dict[str, Any]: ...
def simulate(
    scenario_or_path: _Scenario, overrides: Sequence[str] = ...
) -> Tuple[
    List[Tuple[int, float, npt.NDArray[np.float64]]],
    List[Tuple[int, float, npt.NDArray[np.float64], Optional[List[int]]]],
]:
    """The scenario's simulated scans (k, t, z) and truth (k, t, x, ids)."""
def check_scenario(scenario_or_path: _Scenario, overrides: Sequence[str] = ...) -> Dict[str, Any]:
    """The scenario's checked tables, as a dict."""
