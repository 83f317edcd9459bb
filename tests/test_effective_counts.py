"""People per cell and effective counts, against loops and a case with a known answer."""

import numpy as np
import pytest
from helpers import loop_cell

from bff_jax import Grid, transition_counts
from bff_jax.alpha import fit_alpha
from bff_jax.effective_counts import (
    counts_by_person,
    cumulative_people_per_cell,
    effective_counts,
    people_per_cell,
)

GRID = Grid((0.0, 0.0), 1.0, (4, 5))


def random_observations(rng, n=300, people=25):
    pid = rng.integers(1, people + 1, n)
    x, y = rng.uniform(-0.5, 5.5, n), rng.uniform(-0.5, 4.5, n)  # some outside the grid
    return pid, x, y, rng.uniform(-np.pi, np.pi, n)


def loop_people(grid, pid, x, y):
    seen = {}
    for p, xi, yi in zip(pid, x, y):
        c = loop_cell(grid, xi, yi)
        if c is not None:
            seen.setdefault(c, set()).add(int(p))
    out = np.zeros(grid.shape, np.int32)
    for c, s in seen.items():
        out[c] = len(s)
    return out


def test_people_per_cell_and_its_cumulative_form_match_loops():
    rng = np.random.default_rng(0)
    pid, x, y, _ = random_observations(rng)
    got = people_per_cell(GRID, pid, x, y)
    assert got.dtype == np.int32 and got.shape == GRID.shape
    np.testing.assert_array_equal(got, loop_people(GRID, pid, x, y))
    sizes = np.array([0, 1, 17, 150, 300])
    cum = cumulative_people_per_cell(GRID, pid, x, y, sizes)
    assert cum.shape == (5, *GRID.shape) and cum.dtype == np.int32
    for t, n in enumerate(sizes):
        np.testing.assert_array_equal(cum[t], loop_people(GRID, pid[:n], x[:n], y[:n]))
    with pytest.raises(ValueError, match="sizes"):
        cumulative_people_per_cell(GRID, pid, x, y, [301])
    with pytest.raises(ValueError, match="equal length"):
        people_per_cell(GRID, pid[:-1], x, y)


def test_effective_counts_keep_the_floor_field_and_count_people():
    rng = np.random.default_rng(1)
    pid, x, y, a = random_observations(rng)
    counts, people = counts_by_person(GRID, pid, x, y, a)
    eff = effective_counts(counts, people)
    n = counts.sum(-1)
    for r in range(GRID.shape[0]):
        for c in range(GRID.shape[1]):
            if n[r, c]:
                np.testing.assert_allclose(eff[r, c], counts[r, c] * people[r, c] / n[r, c])
                assert eff[r, c].sum() == pytest.approx(people[r, c])
            else:
                assert not eff[r, c].any()
    with pytest.raises(ValueError, match="people: expected shape"):
        effective_counts(counts, people[:2])
    bad = people.copy()
    bad[n > 0] = n[n > 0] + 1
    with pytest.raises(ValueError, match="between 1 and N"):
        effective_counts(counts, bad)


def test_effective_alpha_of_repeated_sightings_equals_the_alpha_of_single_sightings():
    # Each person is seen once per cell (data d1); seeing every person m times there (d_m) multiplies the
    # counts by m. Effective counts of d_m equal the counts of d1, so their alpha is d1's alpha; the raw fit
    # on d_m reads the repeats as agreement and gives a smaller alpha.
    rng = np.random.default_rng(2)
    n = 400
    x, y = rng.uniform(0, 5, n), rng.uniform(0, 4, n)
    angles = rng.normal(0.3, 1.2, n)
    pid = np.arange(n)
    prior = rng.dirichlet(np.full(8, 3.0), GRID.shape)
    q1 = np.asarray(transition_counts(GRID, x, y, angles))
    m = 6
    xs, ys, az, ps = (np.repeat(v, m) for v in (x, y, angles, pid))
    qm, people = counts_by_person(GRID, ps, xs, ys, az)
    np.testing.assert_array_equal(qm, m * q1)
    np.testing.assert_allclose(effective_counts(qm, people), q1)
    a1 = fit_alpha(prior, q1)
    assert fit_alpha(prior, effective_counts(qm, people)) == pytest.approx(a1, rel=1e-6)
    assert fit_alpha(prior, qm) < a1
