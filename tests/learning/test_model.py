"""The PCA percept model, eq. 1-4, on hand-computed cases and as properties."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from learning.model import DEFAULT_C, PerceptModel
from perception.files import DataFormatError


def test_one_dimensional_hand_computed():
    # X = [1, 3]: mean 2, 1/n variance 1, sigma 1, tau = 2.5.
    model = PerceptModel().fit([[1.0], [3.0]])
    assert model.mean_ == pytest.approx([2.0])
    assert model.eigenvalues_ == pytest.approx([1.0])
    assert model.sigma_ == pytest.approx([1.0])
    assert model.tau_ == pytest.approx([2.5])
    assert model.project([3.0]) == pytest.approx([1.0])
    assert model.activation([3.0]) == pytest.approx(0.6)  # 1 - 1/2.5
    assert model.margin([3.0]) == pytest.approx(0.4)
    assert model.activation([4.4]) == pytest.approx(0.04)
    # Membership is strict: |v'| = tau is outside (eq. 3).
    assert model.membership([4.5]) == 0 and model.activation([4.5]) == 0.0
    assert model.membership([-0.4]) == 1 and model.membership([-0.5]) == 0


def test_two_dimensional_hand_computed():
    # 1/n covariance of these four points is diag(0.5, 2): components (0, 1) then (1, 0).
    X = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 2.0], [0.0, -2.0]])
    model = PerceptModel().fit(X)
    assert model.mean_ == pytest.approx([0.0, 0.0])
    assert model.eigenvalues_ == pytest.approx([2.0, 0.5])
    assert np.abs(model.components_) == pytest.approx(np.array([[0.0, 1.0], [1.0, 0.0]]))
    assert model.tau_ == pytest.approx([2.5 * np.sqrt(2.0), 2.5 * np.sqrt(0.5)])
    v = [0.5, 1.0]
    assert np.abs(model.project(v)) == pytest.approx([1.0, 0.5])
    ratio = 1.0 / (2.5 * np.sqrt(2.0))  # both components: 1/3.536 = 0.5/1.768
    assert model.margin(v) == pytest.approx(ratio)
    assert model.activation(v) == pytest.approx(1.0 - ratio)
    # Inside along e_1 (|v'_1| = 0) but outside along e_2: the conjunction rejects it.
    assert model.membership([2.0, 0.0]) == 0
    assert model.margin([2.0, 0.0]) == pytest.approx(2.0 / (2.5 * np.sqrt(0.5)))
    assert model.log_volume() == pytest.approx(np.log(2 * model.tau_[0]) + np.log(2 * model.tau_[1]))


def test_batch_queries_match_single_queries():
    rng = np.random.default_rng(0)
    model = PerceptModel().fit(rng.normal(size=(30, 3)))
    V = rng.normal(size=(25, 3))
    assert model.membership(V).tolist() == [model.membership(v) for v in V]
    assert model.activation(V) == pytest.approx([model.activation(v) for v in V])
    assert model.margin(V) == pytest.approx([model.margin(v) for v in V])
    assert [model.evaluate(v) for v in V] == [(m, pytest.approx(a)) for m, a in zip(model.membership(V), model.activation(V))]


def test_single_demonstration_uses_the_sigma_floor():
    eps = 0.02
    model = PerceptModel.for_percept(eps).fit([[0.4, -0.1]])
    assert model.sigma_floor == pytest.approx(eps / DEFAULT_C)
    # The tolerance along every direction is the noise threshold itself.
    assert model.tau_ == pytest.approx([eps, eps])
    assert model.membership([0.4, -0.1]) == 1 and model.activation([0.4, -0.1]) == pytest.approx(1.0)
    assert model.membership([0.4 + 0.019, -0.1]) == 1
    assert model.membership([0.4 + 0.021, -0.1]) == 0


def test_zero_variance_component_is_floored_and_others_are_not():
    X = np.array([[0.0, 1.0], [2.0, 1.0], [4.0, 1.0]])  # no spread in y
    model = PerceptModel(sigma_floor=0.01).fit(X)
    assert model.sigma_ == pytest.approx([np.sqrt(8.0 / 3.0), 0.01])
    assert all(model.membership(x) == 1 for x in X)


def test_degenerate_data_without_a_floor_is_an_error_that_says_the_fix():
    with pytest.raises(ValueError, match="sigma_floor"):
        PerceptModel().fit([[1.0, 2.0]])


@pytest.mark.parametrize(
    "kwargs, message",
    [({"c": 0}, r"c=0 must be"), ({"c": float("nan")}, r"c=nan"), ({"sigma_floor": -1.0}, r"sigma_floor=-1.0")],
)
def test_parameters_are_validated_quoting_the_bad_value(kwargs, message):
    with pytest.raises(ValueError, match=message):
        PerceptModel(**kwargs).fit([[1.0], [2.0]])


def test_bad_data_and_queries_are_refused():
    with pytest.raises(ValueError, match="finite"):
        PerceptModel().fit([[1.0], [np.nan]])
    with pytest.raises(ValueError, match="shape"):
        PerceptModel().fit(np.zeros((0, 2)))
    model = PerceptModel(sigma_floor=0.1).fit([[0.0, 0.0], [1.0, 1.0]])
    with pytest.raises(ValueError, match="dimension 2"):
        model.membership([1.0, 2.0, 3.0])
    with pytest.raises(RuntimeError, match="not fitted"):
        PerceptModel().activation([0.0])


def test_agrees_with_an_independent_eigh_computation():
    rng = np.random.default_rng(0)
    for m in (1, 2, 5, 16):
        X = rng.normal(size=(40, m)) @ rng.normal(size=(m, m))
        model = PerceptModel().fit(X)
        mean = X.mean(axis=0)
        C = (X - mean).T @ (X - mean) / len(X)
        w, V = np.linalg.eigh(C)
        w, V = w[::-1], V[:, ::-1]
        assert model.mean_ == pytest.approx(mean)
        assert model.eigenvalues_ == pytest.approx(w, abs=1e-12)
        # Same component subspaces: each component is +- the eigenvector (distinct eigenvalues).
        assert np.abs(np.sum(model.components_ * V.T, axis=1)) == pytest.approx(np.ones(m))
        assert model.sigma_ == pytest.approx(np.sqrt(np.clip(w, 0, None)), rel=1e-9)


def test_refit_is_reproducible_including_component_signs():
    X = np.random.default_rng(1).normal(size=(10, 4))
    a, b = PerceptModel().fit(X), PerceptModel().fit(X.copy())
    assert np.array_equal(a.components_, b.components_)


def _rotation(angles):
    R = np.eye(3)
    for axis, angle in enumerate(angles):
        c, s = np.cos(angle), np.sin(angle)
        G = np.eye(3)
        i, j = [k for k in range(3) if k != axis]
        G[i, i], G[i, j], G[j, i], G[j, j] = c, -s, s, c
        R = R @ G
    return R


well_spread = arrays(np.float64, (12, 3), elements=st.floats(-1, 1, allow_nan=False)).filter(
    lambda X: np.min(np.diff(np.sort(np.linalg.eigvalsh(np.cov(X.T, bias=True))))) > 1e-3
)


@settings(max_examples=60, deadline=None)
@given(X=well_spread, angles=st.tuples(*[st.floats(-np.pi, np.pi)] * 3), q=arrays(np.float64, (3,), elements=st.floats(-2, 2)))
def test_membership_and_activation_are_rotation_invariant(X, angles, q):
    R = _rotation(angles)
    model = PerceptModel(sigma_floor=1e-6).fit(X)
    rotated = PerceptModel(sigma_floor=1e-6).fit(X @ R.T)
    assert rotated.activation(R @ q) == pytest.approx(model.activation(q), abs=1e-7)
    if abs(model.margin(q) - 1.0) > 1e-7:
        assert rotated.membership(R @ q) == model.membership(q)


@settings(max_examples=60, deadline=None)
@given(
    X=arrays(np.float64, st.tuples(st.integers(1, 15), st.integers(1, 4)), elements=st.floats(-5, 5)),
    direction=arrays(np.float64, (4,), elements=st.floats(-1, 1)),
)
def test_activation_is_one_at_the_prototype_and_falls_along_a_ray(X, direction):
    model = PerceptModel(sigma_floor=0.05).fit(X)
    m = X.shape[1]
    d = direction[:m]
    if np.linalg.norm(d) < 1e-6:
        d = np.ones(m)
    assert model.activation(model.mean_) == pytest.approx(1.0)
    assert model.membership(model.mean_) == 1
    steps = np.linspace(0.0, 3.0 * model.tau_.max() / np.linalg.norm(d), 40)
    a = model.activation(model.mean_ + steps[:, None] * d)
    assert np.all((a >= 0.0) & (a <= 1.0))
    assert np.all(np.diff(a) <= 1e-12)
    assert a[-1] == 0.0  # far enough out it is outside the model


@settings(max_examples=40, deadline=None)
@given(X=arrays(np.float64, st.tuples(st.integers(1, 10), st.integers(1, 5)), elements=st.floats(-3, 3)))
def test_json_round_trip_is_identity(X):
    model = PerceptModel(sigma_floor=0.01).fit(X)
    again = PerceptModel.from_json(json.loads(json.dumps(model.to_json())))
    for name in ("mean_", "components_", "eigenvalues_", "sigma_", "tau_"):
        assert np.array_equal(getattr(model, name), getattr(again, name))
    assert again.n_samples_ == model.n_samples_ and again.c == model.c


def test_extension_hand_computed():
    # The four points of the 2-D case: components (0, 1) then (1, 0), tau = (3.536, 1.768).
    model = PerceptModel().fit(np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 2.0], [0.0, -2.0]]))
    t1, t2 = 2.5 * np.sqrt(2.0), 2.5 * np.sqrt(0.5)
    # (0.5, 5) lies beyond tau_1 along e_1 = (0, 1); (0.2, 0) is already inside.
    grown = model.extended([[0.5, 5.0], [0.2, 0.0]], pad=0.1)
    # Along e_1 the box now runs from -t1 to 5.1; along e_2 it stays at +-t2.
    assert grown.tau_ == pytest.approx([(5.1 + t1) / 2, t2])
    assert grown.mean_ == pytest.approx([0.0, (5.1 - t1) / 2])
    assert grown.sigma_ == pytest.approx(grown.tau_ / DEFAULT_C)
    assert np.array_equal(grown.components_, model.components_) and grown.n_samples_ == 6
    assert grown.membership([[0.5, 5.0], [0.2, 0.0]]).tolist() == [1, 1]
    assert grown.membership([0.0, -t1 + 1e-6]) == 1 and grown.membership([0.0, 5.2]) == 0
    assert model.tau_ == pytest.approx([t1, t2])  # the original is untouched
    # Values already inside, pad included, change nothing.
    same = model.extended([[0.0, 0.0]], pad=0.1)
    assert same.tau_ == pytest.approx(model.tau_) and same.mean_ == pytest.approx(model.mean_)
    with pytest.raises(ValueError, match="pad=-1"):
        model.extended([[0.0, 0.0]], pad=-1)
    with pytest.raises(ValueError, match="at least one value"):
        model.extended(np.zeros((0, 2)), pad=0.1)


@settings(max_examples=60, deadline=None)
@given(
    X=arrays(np.float64, st.tuples(st.integers(1, 10), st.just(2)), elements=st.floats(-1, 1)),
    new=arrays(np.float64, st.tuples(st.integers(1, 6), st.just(2)), elements=st.floats(-3, 3)),
    pad=st.floats(0.0, 0.2),
)
def test_extension_holds_the_region_and_the_values_and_is_minimal(X, new, pad):
    from learning.concepts import region_contains

    model = PerceptModel(sigma_floor=0.05).fit(X)
    grown = model.extended(new, pad=pad)
    assert region_contains(grown, model, tol=1e-9)
    P = grown.project(new)
    assert np.all(np.abs(P) <= grown.tau_ - pad + 1e-9)
    # Minimal: each side of the box touches the old box or a value with its pad.
    old = model.project(grown.mean_)  # the new centre in the old frame
    Q = model.project(new)
    for i in range(2):
        lo, hi = old[i] - grown.tau_[i], old[i] + grown.tau_[i]
        assert lo == pytest.approx(min(-model.tau_[i], Q[:, i].min() - pad), abs=1e-9)
        assert hi == pytest.approx(max(model.tau_[i], Q[:, i].max() + pad), abs=1e-9)
    again = PerceptModel.from_json(json.loads(json.dumps(grown.to_json())))
    assert np.allclose(again.tau_, grown.tau_) and np.array_equal(again.membership(new), grown.membership(new))


def test_values_bunched_in_one_part_of_a_model_do_not_narrow_it_when_pooled():
    rng = np.random.default_rng(3)
    X = rng.uniform([0.2, -0.4], [0.5, -0.1], size=(40, 2))
    model = PerceptModel(sigma_floor=0.004).fit(X)
    # A teacher who always uses the same spot, a third of the way to one corner: pooled as
    # moments alone, these ten values shrink the spread along both axes by about 5 %.
    spot = model.mean_ + 0.3 * model.tau_ @ model.components_
    pooled = model.pooled(np.tile(spot, (10, 1)))
    assert pooled.n_samples_ == 50
    assert pooled.mean_ == pytest.approx((40 * model.mean_ + 10 * spot) / 50)
    # Along each pooled axis, at least the model's own spread along it.
    own = model.components_.T @ np.diag(model.sigma_**2) @ model.components_
    along = np.sqrt(np.einsum("ki,ij,kj->k", pooled.components_, own, pooled.components_))
    assert np.all(pooled.sigma_ >= along - 1e-12)
    # The far side of the region, near its edge, is still held.
    far = model.mean_ - 0.92 * model.tau_[:, None] * model.components_
    assert np.all(pooled.membership(far) == 1)
    # Values that widen it still do.
    wide = model.pooled(model.mean_ + np.array([[1.0], [-1.0]]) * 1.5 * model.tau_ @ model.components_)
    assert np.all(wide.tau_ > model.tau_)


def test_a_model_is_refined_by_the_values_it_holds_only():
    rng = np.random.default_rng(4)
    model = PerceptModel(sigma_floor=0.004).fit(rng.uniform([0.2, -0.4], [0.5, -0.1], size=(40, 2)))
    inside = model.mean_ + np.array([[0.5], [-0.5]]) * model.tau_ @ model.components_
    outside = model.mean_ + 3.0 * model.tau_ @ model.components_
    refined = model.refined(np.vstack([inside, outside]))
    # Pooled with the two values it holds; the third, an outlier of the choice, is left out.
    assert refined.n_samples_ == 42
    assert refined.mean_ == pytest.approx(model.pooled(inside).mean_)
    assert refined.membership(outside) == 0
    # Holding none of them, it is itself.
    assert model.refined(outside[None, :]) is model


def test_a_model_square_with_its_frame_hand_computed():
    # Spots along a diagonal: the principal axes are the diagonal's, the frame's are x and y.
    X = np.array([[0.0, 0.0], [0.1, 0.1], [0.2, 0.2], [0.3, 0.1]])
    model = PerceptModel(sigma_floor=0.004, axes="frame").fit(X)
    assert np.array_equal(model.components_, np.eye(2))
    assert model.mean_ == pytest.approx([0.15, 0.1])
    assert model.sigma_ == pytest.approx(np.sqrt([0.0125, 0.005]))
    assert model.eigenvalues_ == pytest.approx([0.0125, 0.005])
    # A corner of the values' bounding box: outside the principal box, inside the frame's.
    corner = [0.3, 0.0]
    assert PerceptModel(sigma_floor=0.004).fit(X).membership(corner) == 0
    assert model.membership(corner) == 1
    # One value: the floor along both axes, as with the principal axes.
    one = PerceptModel(sigma_floor=0.004, axes="frame").fit([[0.2, 0.3]])
    assert one.tau_ == pytest.approx([0.01, 0.01])


@settings(max_examples=40, deadline=None)
@given(X=arrays(np.float64, st.tuples(st.integers(1, 10), st.integers(1, 4)), elements=st.floats(-3, 3)),
       Y=arrays(np.float64, st.tuples(st.integers(1, 5), st.integers(4, 4)), elements=st.floats(-3, 3)))
def test_a_model_square_with_its_frame_stays_so_when_pooled_extended_or_loaded(X, Y):
    model = PerceptModel(sigma_floor=0.01, axes="frame").fit(X)
    m = X.shape[1]
    Y = Y[:, :m]
    for derived in (model.pooled(Y), model.extended(Y, pad=0.01), model.refined(Y)):
        assert derived.axes == "frame" and np.array_equal(derived.components_, np.eye(m))
    # Pooled, each axis keeps at least the model's own spread.
    assert np.all(model.pooled(Y).sigma_ >= model.sigma_ - 1e-12)
    again = PerceptModel.from_json(json.loads(json.dumps(model.to_json())))
    assert again.axes == "frame"
    for name in ("mean_", "components_", "eigenvalues_", "sigma_", "tau_"):
        assert np.array_equal(getattr(model, name), getattr(again, name))


def test_files_without_axes_hold_pca_models_and_bad_axes_are_refused():
    model = PerceptModel(sigma_floor=0.01).fit([[0.0, 0.0], [0.1, 0.2], [0.3, 0.1]])
    data = model.to_json()
    assert "axes" not in data  # the paper's models' files are as they were
    assert PerceptModel.from_json(data).axes == "pca"
    with pytest.raises(DataFormatError, match=r"model.axes: expected one of \['pca', 'frame'\], got 'diagonal'"):
        PerceptModel.from_json({**data, "axes": "diagonal"})
    with pytest.raises(DataFormatError, match="a model with axes 'frame' has the identity as components"):
        PerceptModel.from_json({**data, "axes": "frame"})
    with pytest.raises(ValueError, match=r"axes='diagonal' must be one of \('pca', 'frame'\)"):
        PerceptModel(axes="diagonal").fit([[0.0]])
