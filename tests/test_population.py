"""Empirical-Bayes population model: recovery of mu and tau, shrinkage where the data are thin."""

import json
import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from lipcal.errors import NotEnoughDataError, NotFittedError, ParameterError
from lipcal.population import PopulationModel

Z = 1.959964


def simulate(rng, n, mu, tau, se):
    """Speakers' true log-xi from N(mu, tau), each measured with its own se; rows as a speaker fit reports them."""
    theta = rng.normal(mu, tau, n)
    y = theta + rng.normal(0, 1, n) * se
    rows = [(f"s{i}", "lower_lip", "xi", math.exp(v), math.exp(v - Z * e), math.exp(v + Z * e))
            for i, (v, e) in enumerate(zip(y, se))]
    return theta, y, rows


def test_recovers_population_and_shrinks_toward_it(rng):
    n, mu, tau = 400, math.log(0.3), 0.15
    se = rng.uniform(0.05, 0.4, n)
    theta, y, rows = simulate(rng, n, mu, tau, se)
    pop = PopulationModel().fit(rows)
    # REML with 400 speakers: sd of mu_hat ~ sqrt(mean(tau^2+se^2)/n) ~ 0.013 on the log scale; 4 sd
    assert math.log(pop.mu_[("lower_lip", "xi")]) == pytest.approx(mu, abs=0.05)
    # sd of tau_hat ~ a few hundredths with this se mix; 0.05 is > 2.5 sd
    assert pop.tau_[("lower_lip", "xi")] == pytest.approx(tau, abs=0.05)
    pooled = np.array([math.log(pop.pooled_[(f"s{i}", "lower_lip", "xi")][0]) for i in range(n)])
    # the normal-normal posterior mean has lower mean squared error than the raw estimates (James-Stein)
    assert np.mean((pooled - theta) ** 2) < 0.8 * np.mean((y - theta) ** 2)
    narrow = np.array([pop.pooled_[(f"s{i}", "lower_lip", "xi")][3] for i in range(n)])
    # thinner data (larger se) borrows more strength: narrowing grows with se
    assert np.corrcoef(se, narrow)[0, 1] > 0.9
    # coverage of the pooled 95% intervals of the true values (binomial sd at n=400 is 1.1%)
    lo = np.log([pop.pooled_[(f"s{i}", "lower_lip", "xi")][1] for i in range(n)])
    hi = np.log([pop.pooled_[(f"s{i}", "lower_lip", "xi")][2] for i in range(n)])
    assert 0.91 <= np.mean((lo <= theta) & (theta <= hi)) <= 0.99


def test_identical_precise_speakers_barely_move(rng):
    # tau >> se: B = se^2 / (se^2 + tau^2) ~ 0, each speaker keeps its own estimate
    _, y, rows = simulate(rng, 30, 0.0, 1.0, np.full(30, 0.01))
    pop = PopulationModel().fit(rows)
    for i, v in enumerate(y):
        m, lo, hi, narrowing = pop.pooled_[(f"s{i}", "lower_lip", "xi")]
        assert math.log(m) == pytest.approx(v, abs=0.002) and narrowing < 0.01


def test_too_few_speakers_and_bad_rows():
    rows = [("a", "lower_lip", "xi", 0.3, 0.25, 0.35), ("b", "lower_lip", "xi", 0.3, 0.25, 0.35)]
    with pytest.raises(NotEnoughDataError, match="at least 3"):
        PopulationModel().fit(rows)
    with pytest.raises(ParameterError, match="positive"):
        PopulationModel().fit([("a", "lower_lip", "wn", -1.0, -2.0, 1.0)])
    with pytest.raises(ParameterError, match="inside"):
        PopulationModel().fit([("a", "lower_lip", "xi", 0.5, 0.1, 0.2)])
    with pytest.raises(NotFittedError):
        PopulationModel().summary()


def test_force_slope_pooled_on_its_own_scale(rng):
    rows = [(f"s{i}", "upper_lip", "force_slope", m, m - 5, m + 5) for i, m in enumerate(rng.normal(10, 3, 8))]
    rows.append(("neg", "upper_lip", "force_slope", -2.0, -30.0, 26.0))
    pop = PopulationModel().fit(rows)
    m, lo, hi, narrowing = pop.pooled_[("neg", "upper_lip", "force_slope")]
    assert m > -2.0 and narrowing > 0.5 and pop.summary()[0]["scale"] == "linear"


def test_speaker_table_reads_finished_folders_without_the_corpus_module(tmp_path):
    # the population model reads a corpus's output folders on its own: lipcal.corpus (which fits it) stays unloaded
    force = {"model": "linear", "slope": {"mean": 2.0, "ci95": [1.0, 3.0]}}
    prof = {"regions": {"lower_lip": {"xi": {"mean": 0.3, "ci95": [0.25, 0.35]}, "force": force}}}
    for spk in ("done", "unfinished"):
        (tmp_path / spk).mkdir()
        (tmp_path / spk / "profile.json").write_text(json.dumps(prof))
    (tmp_path / "done" / "result.json").write_text("{}")
    code = textwrap.dedent(f"""
        import sys, types
        from lipcal.population import speaker_table
        jobs = [types.SimpleNamespace(speaker=s) for s in ("done", "unfinished", "missing")]
        print(speaker_table(jobs, {str(tmp_path)!r}))
        print("lipcal.corpus" in sys.modules)
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    rows, corpus_loaded = proc.stdout.strip().splitlines()
    expected = [("done", "lower_lip", "force_slope", 2.0, 1.0, 3.0), ("done", "lower_lip", "xi", 0.3, 0.25, 0.35)]
    assert rows == repr(expected)
    assert corpus_loaded == "False"
