"""The PCA model of one continuous percept (Chao, Cakmak & Thomaz 2011, eq. 1-4).

Given n demonstration values of an m-dimensional percept, the model keeps the mean mu
(the prototype), the eigen-decomposition of the 1/n covariance (components e_i, rows of
V, eigenvalues sorted descending), sigma_i (the standard deviation of the demonstrations'
projections on e_i) and tau_i = c * sigma_i. A value v projects to v'_i = (v - mu) . e_i;
it is a member when |v'_i| < tau_i for every i, its activation (prototypicality) is
(1/m) sum_i (1 - |v'_i| / tau_i) for members and 0 otherwise, and its margin is
r = max_i |v'_i| / tau_i (r < 1 inside).

With one demonstration, or none of the spread along a component, sigma_i would be 0 and
the model would reject even its own data. sigma_i is floored at `sigma_floor`, which
defaults to the percept's noise threshold divided by c (so the tolerance along a
degenerate direction is the noise threshold itself). The floor is recorded in the model.

With `axes="frame"` the components are the percept's own axes instead of the principal
ones: the box is aligned with the frame the values are measured in. That suits a place
(docs/learner.md, "A place's box is square with its frame"): the regions of a table or a
shelf are bounded by its edges, and the principal axes of where people put things are
their habits, not the region's.
"""

import math
import numbers
from typing import Any

import numpy as np
import numpy.typing as npt

from perception.files import DataFormatError, check_keys, check_number, check_vector

DEFAULT_C = 2.5
PCA, FRAME = "pca", "frame"
AXES = (PCA, FRAME)

FloatArray = npt.NDArray[np.float64]


class PerceptModel:
    """PCA membership model of one percept's values.

    Parameters:
        c: threshold multiplier, tau_i = c * sigma_i (the paper's 2.5).
        sigma_floor: lower bound of every sigma_i, in the percept's units. Required when the
            data can be degenerate (n = 1 or no spread); `for_percept` sets the documented
            default eps / c.
        axes: "pca", the paper's (the components are the covariance's eigenvectors), or
            "frame" (the components are the value's own axes; eigenvalues_ then holds the
            variance along each, in the axes' order).

    Attributes (after `fit`):
        mean_: ndarray of shape (m,), the prototype.
        components_: ndarray of shape (m, m), the eigenvectors e_i as rows, sorted by
            decreasing eigenvalue.
        eigenvalues_: ndarray of shape (m,), eigenvalues of the 1/n covariance, descending.
        sigma_: ndarray of shape (m,), floored standard deviations of the projections.
        tau_: ndarray of shape (m,), c * sigma_.
        n_samples_: the number n of values fitted.
        n_features_in_: the dimension m.
    """

    def __init__(self, c: float = DEFAULT_C, *, sigma_floor: float = 0.0, axes: str = PCA) -> None:
        self.c = c
        self.sigma_floor = sigma_floor
        self.axes = axes

    @classmethod
    def for_percept(cls, eps: float, *, c: float = DEFAULT_C) -> "PerceptModel":
        """A model with the documented sigma floor of a percept with noise threshold eps."""
        return cls(c=c, sigma_floor=eps / c)

    def _validate_params(self) -> None:
        if isinstance(self.c, bool) or not isinstance(self.c, numbers.Real) or not (
            math.isfinite(self.c) and self.c > 0
        ):
            raise ValueError(f"c={self.c!r} must be a finite number > 0")
        if isinstance(self.sigma_floor, bool) or not isinstance(self.sigma_floor, numbers.Real) or not (
            math.isfinite(self.sigma_floor) and self.sigma_floor >= 0
        ):
            raise ValueError(f"sigma_floor={self.sigma_floor!r} must be a finite number >= 0")
        if self.axes not in AXES:
            raise ValueError(f"axes={self.axes!r} must be one of {AXES}")

    def fit(self, X: npt.ArrayLike) -> "PerceptModel":
        """Fit the model to demonstration values.

        Args:
            X: array-like of shape (n_samples, m): one row per demonstration (the paper's
                m x n matrix M, transposed).

        Returns:
            self.
        """
        self._validate_params()
        X = np.asarray(X, dtype=np.float64)
        if X.ndim == 1:
            X = X[:, None]
        if X.ndim != 2 or X.shape[0] < 1 or X.shape[1] < 1:
            raise ValueError(f"X must have shape (n_samples >= 1, m >= 1), got shape {X.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError("X must hold finite values (found NaN or inf)")
        n, m = X.shape
        mean = X.mean(axis=0)
        centred = X - mean
        covariance = centred.T @ centred / n
        eigenvalues, components = _axes(covariance, self.axes)
        projected = centred @ components.T
        sigma = np.sqrt(np.mean(projected**2, axis=0))
        sigma = np.maximum(sigma, self.sigma_floor)
        if np.any(sigma <= 0):
            raise ValueError(
                "the data has no spread along some component and sigma_floor=0; set "
                "sigma_floor > 0 (PerceptModel.for_percept(eps) uses eps / c)"
            )
        self.mean_ = mean
        self.components_ = components
        self.eigenvalues_ = eigenvalues
        self.sigma_ = sigma
        self.tau_ = self.c * sigma
        self.n_samples_ = n
        self.n_features_in_ = m
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "tau_"):
            raise RuntimeError("this PerceptModel is not fitted yet; call fit(X) first")

    def _as_queries(self, V: npt.ArrayLike) -> tuple[FloatArray, bool]:
        """Queries as a (k, m) batch, and whether a single value (a number or shape (m,))
        was given; a batch is always 2-D."""
        self._check_fitted()
        Q = np.asarray(V, dtype=np.float64)
        single = Q.ndim <= 1
        Q = Q.reshape(1, -1) if single else Q
        if Q.ndim != 2 or Q.shape[1] != self.n_features_in_:
            raise ValueError(
                f"values of shape {np.shape(V)} do not fit a model of dimension {self.n_features_in_}: "
                f"give one value of shape ({self.n_features_in_},) or a batch of shape (k, {self.n_features_in_})"
            )
        return Q, single

    def project(self, V: npt.ArrayLike) -> FloatArray:
        """Eq. 1: v'_i = (v - mu) . e_i, for one value (m,) or a batch (k, m)."""
        Q, single = self._as_queries(V)
        P = (Q - self.mean_) @ self.components_.T
        return P[0] if single else P

    def _normalised(self, V: npt.ArrayLike) -> tuple[FloatArray, bool]:
        Q, single = self._as_queries(V)
        return np.abs((Q - self.mean_) @ self.components_.T) / self.tau_, single

    def margin(self, V: npt.ArrayLike) -> FloatArray | float:
        """r(v) = max_i |v'_i| / tau_i: below 1 inside the model, 0 at the prototype."""
        Z, single = self._normalised(V)
        r = Z.max(axis=1)
        return float(r[0]) if single else r

    def membership(self, V: npt.ArrayLike) -> FloatArray | int:
        """Eq. 3: 1 when |v'_i| < tau_i for all i, else 0."""
        Z, single = self._normalised(V)
        member = np.all(Z < 1.0, axis=1).astype(int)
        return int(member[0]) if single else member

    def activation(self, V: npt.ArrayLike) -> FloatArray | float:
        """Eq. 4: the mean of (1 - |v'_i| / tau_i) for members, 0 for non-members."""
        Z, single = self._normalised(V)
        a = np.where(np.all(Z < 1.0, axis=1), np.mean(1.0 - Z, axis=1), 0.0)
        return float(a[0]) if single else a

    def evaluate(self, value: npt.ArrayLike) -> tuple[int, float]:
        """(M(v), a'(v)) for one value: the grounded percept's value and activation."""
        Z, _ = self._normalised(np.asarray(value, dtype=np.float64).reshape(-1))
        z = Z[0]
        if np.all(z < 1.0):
            return 1, float(np.mean(1.0 - z))
        return 0, 0.0

    def extended(self, X: npt.ArrayLike, *, pad: float) -> "PerceptModel":
        """The smallest region, a box in this model's own PCA frame, that holds this model's
        region and the values X, each at least `pad` inside its edges (the minimal
        generalisation of a concept to new examples, as Find-S makes it).

        The components stay; the prototype moves to the new box's centre and tau_i to its
        half-widths (sigma_i = tau_i / c). The eigenvalues are kept: they describe the
        data the frame was fitted on, and n_samples_ counts X as well.
        """
        self._check_fitted()
        if not (isinstance(pad, numbers.Real) and math.isfinite(pad) and pad >= 0):
            raise ValueError(f"pad={pad!r} must be a finite number >= 0")
        Q, _ = self._as_queries(X)
        if len(Q) == 0 or not np.all(np.isfinite(Q)):
            raise ValueError("X must hold at least one value, all finite")
        P = (Q - self.mean_) @ self.components_.T
        lo = np.minimum(-self.tau_, P.min(axis=0) - pad)
        hi = np.maximum(self.tau_, P.max(axis=0) + pad)
        model = PerceptModel(c=self.c, sigma_floor=self.sigma_floor, axes=self.axes)
        model.mean_ = self.mean_ + (lo + hi) / 2 @ self.components_
        model.components_ = self.components_.copy()
        model.eigenvalues_ = self.eigenvalues_.copy()
        model.tau_ = (hi - lo) / 2
        model.sigma_ = model.tau_ / self.c
        model.n_samples_ = self.n_samples_ + len(Q)
        model.n_features_in_ = self.n_features_in_
        return model

    def pooled(self, X: npt.ArrayLike) -> "PerceptModel":
        """The model of this model's values and the values X together: its moments (the
        mean, the covariance as its sigma_ states it, n_samples_ values) pooled with X's,
        refitted (the same c and floor).

        A concept that explains a later task's values is, by that, estimated from more of
        its own examples: its prototype and extent are refined by them, without its
        original values (a library keeps only the model). Its extent is never narrowed by
        them: along each of the pooled axes, sigma is at least this model's own spread.
        Examples bunched in one part of a region (a teacher who always uses the same
        corner) say where that teacher puts things, not that the region is smaller.
        """
        self._check_fitted()
        Q, _ = self._as_queries(X)
        if len(Q) == 0 or not np.all(np.isfinite(Q)):
            raise ValueError("X must hold at least one value, all finite")
        n_self, n = self.n_samples_, len(Q)
        own = self.components_.T @ np.diag(self.sigma_**2) @ self.components_
        second = n_self * (own + np.outer(self.mean_, self.mean_)) + Q.T @ Q
        mean = (n_self * self.mean_ + Q.sum(axis=0)) / (n_self + n)
        covariance = second / (n_self + n) - np.outer(mean, mean)
        eigenvalues, components = _axes((covariance + covariance.T) / 2, self.axes)
        m = self.n_features_in_
        model = PerceptModel(c=self.c, sigma_floor=self.sigma_floor, axes=self.axes)
        model.mean_ = mean
        model.components_ = components
        model.eigenvalues_ = eigenvalues
        own_spread = np.sqrt(np.einsum("ki,ij,kj->k", components, own, components))
        model.sigma_ = np.maximum(np.maximum(np.sqrt(eigenvalues), own_spread), max(self.sigma_floor, 1e-12))
        model.tau_ = self.c * model.sigma_
        model.n_samples_ = n_self + n
        model.n_features_in_ = m
        return model

    def refined(self, X: npt.ArrayLike) -> "PerceptModel":
        """`pooled` with the values of X this model holds; itself when it holds none.

        A concept chosen for values it does not all hold was chosen with those values as
        outliers (the outlier share of docs/learner.md): pooled with them, its extent would
        grow to hold what the choice said it does not, and a later task's "right side of the
        table" pooled with spots all over the table would become "anywhere"."""
        Q, _ = self._as_queries(X)
        held = Q[self.membership(Q).astype(bool)]
        return self.pooled(held) if len(held) else self

    def log_volume(self) -> float:
        """log of prod_i (2 tau_i): the model region's volume (a box in PCA space)."""
        self._check_fitted()
        return float(np.sum(np.log(2.0 * self.tau_)))

    def to_json(self) -> dict[str, Any]:
        self._check_fitted()
        data = {
            "c": self.c,
            "sigma_floor": self.sigma_floor,
            "mean": self.mean_.tolist(),
            "components": self.components_.tolist(),
            "eigenvalues": self.eigenvalues_.tolist(),
            "sigma": self.sigma_.tolist(),
            "n_samples": self.n_samples_,
        }
        # Written only where it is not the paper's, so PCA models' files are as they were.
        return data if self.axes == PCA else {**data, "axes": self.axes}

    @classmethod
    def from_json(cls, data: Any, *, where: str = "model", dim: int | None = None) -> "PerceptModel":
        check_keys(data, where, required=("c", "sigma_floor", "mean", "components", "eigenvalues", "sigma", "n_samples"),
                   optional=("axes",))
        c = check_number(data["c"], f"{where}.c", lo=1e-12)
        # Files from before the key was written hold PCA models.
        axes = data.get("axes", PCA)
        if axes not in AXES:
            raise DataFormatError(f"{where}.axes", f"expected one of {list(AXES)}, got {axes!r}")
        floor = check_number(data["sigma_floor"], f"{where}.sigma_floor", lo=0.0)
        mean = check_vector(data["mean"], f"{where}.mean", dim=dim)
        m = mean.shape[0]
        comps = data["components"]
        if not isinstance(comps, list) or len(comps) != m:
            raise DataFormatError(f"{where}.components", f"expected {m} rows of {m} numbers")
        components = np.array([check_vector(r, f"{where}.components[{i}]", dim=m) for i, r in enumerate(comps)])
        if not np.allclose(components @ components.T, np.eye(m), atol=1e-6):
            raise DataFormatError(f"{where}.components", "the rows are not orthonormal; the model is corrupt")
        eigenvalues = check_vector(data["eigenvalues"], f"{where}.eigenvalues", dim=m)
        sigma = check_vector(data["sigma"], f"{where}.sigma", dim=m)
        if np.any(sigma <= 0):
            raise DataFormatError(f"{where}.sigma", f"every sigma must be > 0, got {sigma.tolist()}")
        n = data["n_samples"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise DataFormatError(f"{where}.n_samples", f"expected an integer >= 1, got {n!r}")
        if axes == FRAME and not np.allclose(components, np.eye(m)):
            raise DataFormatError(f"{where}.components", "a model with axes 'frame' has the identity as components")
        model = cls(c=c, sigma_floor=floor, axes=axes)
        model.mean_ = mean
        model.components_ = components
        model.eigenvalues_ = eigenvalues
        model.sigma_ = sigma
        model.tau_ = c * sigma
        model.n_samples_ = n
        model.n_features_in_ = m
        return model

    def __repr__(self) -> str:
        if not hasattr(self, "tau_"):
            return f"PerceptModel(c={self.c!r}, sigma_floor={self.sigma_floor!r}, axes={self.axes!r})"
        return (
            f"PerceptModel(m={self.n_features_in_}, n={self.n_samples_}, "
            f"prototype={np.round(self.mean_[:4], 4).tolist()}{'...' if self.n_features_in_ > 4 else ''}, "
            f"tau={np.round(self.tau_[:4], 4).tolist()}{'...' if self.n_features_in_ > 4 else ''})"
        )


def _axes(covariance: FloatArray, axes: str) -> tuple[FloatArray, FloatArray]:
    """The variances along a model's components and the components (rows): the principal
    axes, largest variance first, each signed so that its largest entry is positive (a refit
    gives the same basis and files are reproducible), or the value's own axes."""
    m = covariance.shape[0]
    if axes == FRAME:
        return np.clip(np.diag(covariance).copy(), 0.0, None), np.eye(m)
    eigenvalues, vectors = np.linalg.eigh(covariance)
    order = np.argsort(eigenvalues)[::-1]
    components = vectors[:, order].T
    signs = np.sign(components[np.arange(m), np.argmax(np.abs(components), axis=1)])
    components *= np.where(signs == 0, 1.0, signs)[:, None]
    return np.clip(eigenvalues[order], 0.0, None), components
