"""The paper's distances from Python: values against a numpy transcription of the closed forms,
gradients and Hessian blocks against finite differences."""

import numpy as np
import pytest

import rfs


def gauss(x, m, s):
    d = x - m
    return np.exp(-0.5 * d @ np.linalg.solve(s, d)) / np.sqrt(np.linalg.det(2 * np.pi * s))


def cross(fw, fm, fp, gw, gm, gp):
    return sum(
        wi * wj * gauss(mj, mi, pi + pj)
        for wi, mi, pi in zip(fw, fm, fp)
        for wj, mj, pj in zip(gw, gm, gp)
    )


def log_term(fw, fm, fp, gw, gm, gp):
    total = 0.0
    for wi, mi, pi in zip(fw, fm, fp):
        for wj, mj, pj in zip(gw, gm, gp):
            s = pi + pj
            total += wi * wj * np.log(gauss(mj, mi, s))
    return -total


def mixtures(seed=3, n_f=4, n_g=3, d=2):
    rng = np.random.default_rng(seed)

    def spd(k):
        a = rng.normal(size=(k, d, d)) * 0.3
        return a @ a.transpose(0, 2, 1) + 0.4 * np.eye(d)

    f = (rng.uniform(0.5, 1.5, n_f), rng.normal(size=(n_f, d)), spd(n_f))
    g = (rng.uniform(0.5, 1.5, n_g), rng.normal(size=(n_g, d)), spd(n_g))
    return f, g


@pytest.mark.parametrize("kind", ["l2", "l2q", "cs"])
def test_the_value_is_the_closed_form(kind):
    f, g = mixtures()
    jff, jfg, jgg = cross(*f, *f), cross(*f, *g), cross(*g, *g)
    alpha = 0.3 if kind == "l2q" else 0.0
    want = {
        "l2": jff - 2 * jfg + jgg,
        "l2q": jff - 2 * jfg + jgg + alpha * log_term(*f, *g),
        "cs": 0.5 * np.log(jff) + 0.5 * np.log(jgg) - np.log(jfg),
    }[kind]
    d = rfs.distance(kind, rfs.Mixture(*f), rfs.Mixture(*g), alpha=alpha)
    assert d.value == pytest.approx(want, rel=1e-12, abs=1e-14)


@pytest.mark.parametrize("kind", ["l2", "l2q", "cs"])
def test_the_gradient_and_hessian_blocks_match_finite_differences(kind):
    f, g = mixtures(seed=11)
    gm = rfs.Mixture(*g)
    alpha = 0.5 if kind == "l2q" else 0.0
    at = lambda means: rfs.distance(kind, rfs.Mixture(f[0], means, f[2]), gm, alpha=alpha)
    d = at(f[1])
    h = 1e-6
    n, dim = f[1].shape
    for i in range(n):
        for a in range(dim):
            up, down = f[1].copy(), f[1].copy()
            up[i, a] += h
            down[i, a] -= h
            fd = (at(up).value - at(down).value) / (2 * h)
            assert d.gradient[i, a] == pytest.approx(fd, rel=1e-6, abs=1e-8)
            fd_grad = (at(up).gradient[i] - at(down).gradient[i]) / (2 * h)
            assert d.hessian_blocks[i, :, a] == pytest.approx(fd_grad, rel=1e-5, abs=1e-7)


def test_zero_for_a_mixture_against_itself():
    f, _ = mixtures()
    m = rfs.Mixture(*f)
    assert rfs.distance("l2", m, m).value == pytest.approx(0.0, abs=1e-12)
    assert rfs.distance("cs", m, m).value == pytest.approx(0.0, abs=1e-12)
    scaled = rfs.Mixture(3.0 * f[0], f[1], f[2])
    assert rfs.distance("cs", scaled, m).value == pytest.approx(0.0, abs=1e-12)


def test_bad_mixtures_raise_errors_naming_the_problem():
    w, m = np.ones(2), np.zeros((2, 2))
    not_spd = np.array([np.eye(2), [[1.0, 2.0], [2.0, 1.0]]])
    with pytest.raises(rfs.RfsError, match="component 1"):
        rfs.Mixture(w, m, not_spd)
    with pytest.raises(rfs.RfsError, match="covs: has shape"):
        rfs.Mixture(w, m, np.ones((2, 3, 3)))
    with pytest.raises(rfs.RfsError, match="weights: has 3 entries"):
        rfs.Mixture(np.ones(3), m, np.array([np.eye(2)] * 2))
    good = rfs.Mixture(w, m, np.array([np.eye(2)] * 2))
    with pytest.raises(rfs.RfsError, match='kind: "kl" is not a distance'):
        rfs.distance("kl", good, good)
    with pytest.raises(rfs.RfsError, match="dimension"):
        rfs.distance("l2", good, rfs.Mixture(np.ones(1), np.zeros((1, 3)), np.eye(3)[None]))
