"""The Monte Carlo simulator against independent facts.

Tolerances for Monte Carlo estimates come from the simulator's own 95 % interval,
widened to 99.9 % (factor 3.29 / 1.96) when several pairs are checked at once, plus
the Euler bias of the stationary sigma where the reference is the continuous-time
law. Every run is seeded, so the tests are deterministic.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg
from helpers import WIDEN, run_cli, strict_json
from helpers import half_width as _half

import risk_core as rc
from netdesign.cli import main
from risk_core.characteristic_roots import rightmost_roots
from risk_core.simulation import (
    euler_stationary_sigma,
    simulate,
    simulate_distances,
    steps_per_delay,
)

# --------------------------------------------------------------------------- Monte Carlo against exact values


@pytest.mark.slow
def test_paper_four_cycle_random_weights_matches_steady_state(case):
    """sigma_j of the 4-cycle (weights in [0.8, 1.2]) against risk_core.steady_state."""
    graph = rc.with_random_weights(rc.graph_from_spec("pcycle:11:4"), 0.8, 1.2, seed=0)
    r = simulate(graph, paths=400, horizon=40.0, seed=11, progress=False)
    exact = rc.steady_state(graph, tau=case["tau"], beta=case["beta"], g=case["g"]).sigma
    for p, s in zip(r.pairs, exact):
        assert p.sigma_exact == pytest.approx(s, rel=1e-12)
        bias = abs(p.sigma_scheme - s)
        assert abs(p.sigma_mc - s) <= WIDEN * _half(p) + bias
    assert r.steps_per_delay == 1 and r.dt == pytest.approx(case["tau"], rel=1e-12)
    assert all(_half(p) / p.sigma_exact < 0.03 for p in r.pairs)  # the check has teeth


@pytest.mark.parametrize("w", [0.7, 2.0])
def test_two_vehicles_closed_form(w, case):
    """Two vehicles: sigma^2 = 2 c1 f(2 w tau, beta tau), with f from the delay integral directly."""
    c1 = case["g"] ** 2 * case["tau"] ** 3 / (2 * math.pi)
    truth = math.sqrt(2 * c1 * rc.delay_integral(2 * w * case["tau"], case["beta"] * case["tau"]))
    r = simulate([(0, 1, w)], paths=300, horizon=60.0, seed=5, progress=False)
    p = r.pairs[0]
    assert p.sigma_exact == pytest.approx(truth, rel=1e-10)
    assert abs(p.sigma_mc - truth) <= _half(p) * WIDEN + abs(p.sigma_scheme - truth)
    assert p.mean_ci[0] - 0.01 <= case["d"] <= p.mean_ci[1] + 0.01


def test_delay_free_limit_closed_form():
    """Tiny delay: sigma_j^2 -> sum_k (e_j^T q_k)^2 g^2 / (2 beta lambda_k^2), the delay-free OU law.

    The delay correction is O(lambda_n tau) = 3e-3 here; we allow 0.5 % on sigma on top of
    the Monte Carlo interval.
    """
    tau, beta, g = 1e-3, 1.0, 1.5
    lap = rc.graph_from_spec("path:3").laplacian()
    lam, q = np.linalg.eigh(lap)
    e = q[1:] - q[:-1]
    closed = np.sqrt((e[:, 1:] ** 2) @ (g * g / (2 * beta * lam[1:] ** 2)))
    r = simulate("path:3", rc.PlatoonParameters(tau=tau, beta=beta, g=g), paths=200, horizon=20.0, seed=2,
                 progress=False)
    for p, s in zip(r.pairs, closed):
        assert abs(p.sigma_mc - s) <= WIDEN * _half(p) + 5e-3 * s


def test_monte_carlo_follows_the_discrete_chain_not_the_continuous_law():
    """With a coarse step (tau = 0.3, dt = tau) the Euler chain's sigma is 14 % above the continuous one.

    The simulator must agree with the chain's exact stationary sigma (discrete Lyapunov) and
    must *not* agree with the continuous value: the test can fail.
    """
    params = rc.PlatoonParameters(tau=0.3)
    r = simulate("complete:2", params, paths=400, horizon=60.0, dt=0.3, seed=8, progress=False, method="euler")
    p = r.pairs[0]
    assert abs(p.sigma_mc - p.sigma_scheme) <= WIDEN * _half(p)
    assert abs(p.sigma_mc - p.sigma_exact) > 3 * WIDEN * _half(p)


@pytest.mark.slow
def test_confidence_interval_covers_the_truth():
    """60 independent replications: the 95 % interval should cover sigma of the chain ~57 times.

    For a true coverage of 0.95 (sd 1.7 covers), fewer than 51 covers has probability < 0.1 %.
    """
    covered = 0
    for seed in range(60):
        r = simulate("complete:2", paths=40, horizon=40.0, seed=1000 + seed, progress=False)
        p = r.pairs[0]
        covered += p.sigma_ci[0] <= p.sigma_scheme <= p.sigma_ci[1]
    assert covered >= 51


@pytest.mark.slow
def test_sample_risks_and_tail_probabilities():
    """Sample VaR/CVaR/EVaR intervals contain the Gaussian values; tails obey the Chernoff certificate."""
    r = simulate("pcycle:11:6", paths=400, horizon=40.0, seed=3, progress=False)
    for p in r.pairs:
        for m in rc.MEASURES:
            lo, hi = getattr(p, f"{m}_ci")
            half = 0.5 * (hi - lo)
            exact = getattr(p, f"{m}_exact")
            assert lo - (WIDEN - 1) * half <= exact <= hi + (WIDEN - 1) * half, (p.pair, m)
        labels = [t.label for t in p.tail]
        assert labels == ["d/c", "t_var", "t_cvar", "t_evar"]
        for t in p.tail:
            assert t.p_ci[0] <= t.p_mc <= t.p_ci[1]
            assert t.p_gauss <= t.chernoff
            assert abs(t.p_mc - t.p_gauss) <= WIDEN * 0.5 * (t.p_ci[1] - t.p_ci[0]) + 1e-3
        by = {t.label: t for t in p.tail}
        assert by["t_var"].p_gauss == pytest.approx(r.parameters.eps, rel=1e-9)  # VaR threshold is the eps-quantile
        assert by["t_evar"].chernoff == pytest.approx(r.parameters.eps, rel=1e-9)  # EVaR threshold: bound = eps


def test_samples_and_user_thresholds():
    r = simulate("complete:3", paths=30, horizon=10.0, seed=1, progress=False, return_samples=True,
                 thresholds=(0.5, 1.0))
    assert r.samples.shape == (r.samples_per_pair, 2)
    assert [t.label for t in r.pairs[0].tail] == ["x=0.5", "x=1"]
    np.testing.assert_allclose(r.pairs[0].tail[0].p_mc, np.mean(r.samples[:, 0] <= 0.5), rtol=1e-12)
    np.testing.assert_allclose(r.pairs[1].var_mc, rc.sample_risk(r.samples[:, 1], "var")[0], rtol=1e-12)
    np.testing.assert_allclose(r.pairs[1].evar_mc, rc.sample_risk(r.samples[:, 1], "evar")[0], rtol=1e-9)


# --------------------------------------------------------------------------- the kernel against a naive loop


def _naive_paths(lap, *, tau, beta, g, k, steps, paths, seed):
    """Straight from eq. (dyn_platoon): one path at a time, explicit history list, Python loop."""
    n = lap.shape[0]
    h = tau / k
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal((steps, n, paths))  # same stream order as the simulator
    out = np.empty((steps, paths, n - 1))
    for p in range(paths):
        x = np.zeros(n)  # x - y
        v = np.zeros(n)
        hist_x = [np.zeros(n)] * k  # x(t - tau) ... for the last k steps (zero history)
        hist_v = [np.zeros(n)] * k
        for i in range(steps):
            xd, vd = hist_x[0], hist_v[0]  # values k steps ago
            x_new = x + h * v
            v_new = v - h * (lap @ vd) - h * beta * (lap @ xd) + g * math.sqrt(h) * noise[i, :, p]
            hist_x = hist_x[1:] + [x]
            hist_v = hist_v[1:] + [v]
            x, v = x_new, v_new
            out[i, p] = x[1:] - x[:-1]
    return out


@pytest.mark.parametrize("k", [1, 3])
def test_vectorised_kernel_equals_naive_loop(k):
    graph = rc.with_random_weights(rc.graph_from_spec("band:5:2"), seed=4)
    tau, beta, g = 0.05, 0.4, 1.3
    fast = simulate_distances(graph, tau=tau, beta=beta, g=g, dt=tau / k, steps=300, paths=3, seed=9)
    slow = _naive_paths(graph.laplacian(), tau=tau, beta=beta, g=g, k=k, steps=300, paths=3, seed=9)
    np.testing.assert_allclose(fast, slow, rtol=1e-10, atol=1e-12)


def test_sparse_and_dense_laplacians_agree(monkeypatch):
    import risk_core.simulation.scheme as sim

    graph = rc.graph_from_spec("band:30:2")
    dense = simulate_distances(graph, steps=50, paths=4, seed=3)
    monkeypatch.setattr(sim, "_DENSE_MAX_N", 0)
    sparse = simulate_distances(graph, steps=50, paths=4, seed=3)
    np.testing.assert_allclose(sparse, dense, rtol=1e-12, atol=1e-14)


# --------------------------------------------------------------------------- discretisation bias, exactly


def _full_chain_sigma(lap, *, tau, beta, g, k):
    """Stationary distance sigma of the whole Euler chain (no modal decomposition).

    State (a, b, w[n-1..n-k]) in an orthonormal basis U of 1-perp, a = U^T (x - y), b = U^T v.
    """
    n = lap.shape[0]
    h = tau / k
    u = scipy.linalg.null_space(np.ones((1, n)))  # n x (n-1)
    lr = u.T @ lap @ u
    m = n - 1
    dim = m * (k + 2)
    a = np.zeros((dim, dim))
    eye = np.eye(m)
    blk = lambda i: slice(i * m, (i + 1) * m)
    a[blk(0), blk(0)] = eye
    a[blk(0), blk(1)] = h * eye
    a[blk(1), blk(1)] = eye
    a[blk(1), blk(1 + k)] = -h * lr
    a[blk(2), blk(0)] = beta * eye
    a[blk(2), blk(1)] = eye
    for j in range(3, k + 2):
        a[blk(j), blk(j - 1)] = eye
    q = np.zeros((dim, dim))
    q[blk(1), blk(1)] = g * g * h * eye
    cov = scipy.linalg.solve_discrete_lyapunov(a, q)[blk(0), blk(0)]
    dmat = u[1:] - u[:-1]  # distances = D^T U a
    return np.sqrt(np.diag(dmat @ cov @ dmat.T))


@pytest.mark.parametrize("k", [1, 2, 5])
def test_euler_sigma_matches_full_chain(k):
    graph = rc.with_random_weights(rc.graph_from_spec("pcycle:7:4"), seed=2)
    tau, beta, g = 0.05, 0.5, 1.2
    np.testing.assert_allclose(euler_stationary_sigma(graph, tau=tau, beta=beta, g=g, dt=tau / k),
                               _full_chain_sigma(graph.laplacian(), tau=tau, beta=beta, g=g, k=k), rtol=1e-8)


def test_euler_bias_is_first_order_and_small_for_the_case_study(case):
    ss = rc.steady_state("pcycle:11:4", tau=case["tau"], beta=case["beta"], g=case["g"])
    bias = [np.max(np.abs(euler_stationary_sigma("pcycle:11:4", dt=case["tau"] / k) / ss.sigma - 1))
            for k in (1, 2, 4, 64)]
    assert bias[0] < 2.5e-3  # the default dt = tau
    assert bias[1] / bias[0] == pytest.approx(0.5, abs=0.03)  # O(dt)
    assert bias[2] / bias[1] == pytest.approx(0.5, abs=0.03)
    assert bias[3] < 1e-4  # -> the continuous law (delay Lyapunov matrix) as dt -> 0


def test_default_dt_refines_near_the_boundary():
    """lambda tau at 0.8 of the ceiling: dt = tau is unstable for Euler, the default picks a finer grid."""
    tau, beta = 0.01, 1 / 3
    w = 0.8 * rc.stability_ceiling(beta, tau) / 2  # two vehicles: lambda = 2 w
    with pytest.raises(rc.InvalidParameterError, match=r"Euler scheme with dt=0\.01 is unstable.*smaller dt"):
        simulate([(0, 1, w)], paths=20, horizon=1.0, dt=tau, progress=False, method="euler")
    r = simulate([(0, 1, w)], paths=20, horizon=1.0, seed=0, progress=False, method="euler")
    assert r.steps_per_delay > 1
    assert abs(r.pairs[0].sigma_scheme / r.pairs[0].sigma_exact - 1) <= 2.5e-3
    w = 0.97 * rc.stability_ceiling(beta, tau) / 2
    with pytest.raises(rc.InvalidParameterError, match="too close to the stability boundary: give dt explicitly"):
        simulate([(0, 1, w)], paths=20, horizon=1.0, progress=False, method="euler")


# --------------------------------------------------------------------------- rightmost roots and burn-in


def _stepping_rate(lam, tau, beta, k):
    """log of the spectral radius / dt of the explicit Euler matrix of the deterministic mode (fine grid)."""
    h = tau / k
    m = k + 2
    a = np.zeros((m, m))
    a[0, :2] = 1.0, h
    a[1, 1] = 1.0
    a[1, 1 + k] = -h * lam
    a[2, :2] = beta, 1.0
    for j in range(3, m):
        a[j, j - 1] = 1.0
    return float(np.log(np.abs(np.linalg.eigvals(a)).max()) / h)


@pytest.mark.parametrize("tau,beta", [(0.01, 1 / 3), (1.0, 0.5), (1.0, 0.05)])
def test_rightmost_root_against_time_stepping_spectrum(tau, beta):
    limit = rc.stability_ceiling(beta, tau)
    lam = np.array([0.05, 0.3, 0.7]) * limit
    s = rightmost_roots(lam, tau=tau, beta=beta)
    resid = s**2 + lam * s * np.exp(-s * tau) + beta * lam * np.exp(-s * tau)
    np.testing.assert_allclose(np.abs(resid), 0, atol=1e-9 * np.max(np.abs(s) ** 2))
    # Euler's rate has a first-order error; Richardson extrapolation from k = 100, 200 removes it.
    rates = [2 * _stepping_rate(x, tau, beta, 200) - _stepping_rate(x, tau, beta, 100) for x in lam]
    np.testing.assert_allclose(s.real, rates, rtol=2e-3)


def test_rightmost_root_delay_free_limit():
    lam, beta = np.array([0.5, 2.0, 10.0]), 0.4
    s = rightmost_roots(lam, tau=1e-7, beta=beta)
    free = (-lam + np.sqrt((lam * lam - 4 * beta * lam).astype(complex))) / 2
    np.testing.assert_allclose(s, free, rtol=1e-5)


@pytest.mark.slow
def test_burn_in_is_seven_slowest_time_constants(case):
    r = simulate("pcycle:11:4", paths=20, horizon=1.0, seed=0, progress=False)
    lam = rc.steady_state("pcycle:11:4").eigenvalues[1:]
    slowest = -1 / rightmost_roots(lam, tau=case["tau"], beta=case["beta"]).real.max()
    assert r.time_constant == pytest.approx(slowest, rel=1e-12)
    assert r.burn_in == pytest.approx(7 * slowest, abs=r.dt)


# --------------------------------------------------------------------------- reproducibility and errors


def test_seed_reproducibility():
    a = simulate("complete:3", paths=25, horizon=5.0, seed=42, progress=False).to_dict()
    b = simulate("complete:3", paths=25, horizon=5.0, seed=42, progress=False).to_dict()
    c = simulate("complete:3", paths=25, horizon=5.0, seed=43, progress=False).to_dict()
    for d in (a, b, c):
        d.pop("elapsed_s")
        d.pop("vehicle_steps_per_second")
    assert a == b
    assert a["pairs"][0]["sigma_mc"] != c["pairs"][0]["sigma_mc"]


def test_few_paths_use_batches():
    r = simulate("complete:2", paths=4, horizon=50.0, seed=0, progress=False)
    assert r.batches_per_path == 5 and r.paths * r.batches_per_path >= 20
    assert any("shorter than ten" in n for n in r.notes)


@pytest.mark.parametrize("dt", [0.003, 0.011, 0.02])
def test_dt_must_divide_tau(dt):
    with pytest.raises(rc.InvalidParameterError, match=rf"dt must be tau/k.*dt={dt!r}.*tau=0\.01"):
        simulate("complete:3", paths=5, horizon=1.0, dt=dt, progress=False)
    with pytest.raises(rc.InvalidParameterError, match="dt"):
        steps_per_delay(0.01, dt)


def test_dt_within_tolerance_is_accepted():
    assert steps_per_delay(0.01, 0.01 / 3) == 3
    assert steps_per_delay(0.3, 0.1) == 3  # 0.3 / 0.1 = 2.9999999999999996


@pytest.mark.parametrize("make,match", [
    (lambda: rc.graph_from_spec("complete:11", weight=20.0), "stability ceiling"),
    (lambda: [(0, 1, 1.0), (2, 3, 1.0)], "connected components"),
])
def test_unstable_or_disconnected_network_is_an_error(make, match):
    with pytest.raises(rc.InvalidParameterError, match=rf"cannot simulate a stationary platoon: .*{match}"):
        simulate(make(), paths=5, horizon=1.0, progress=False)


def test_beta_tau_at_least_one_is_an_error():
    with pytest.raises(rc.InvalidParameterError, match="beta\\*tau"):
        simulate("complete:3", rc.PlatoonParameters(tau=0.5, beta=2.0), paths=5, horizon=1.0, progress=False)


@pytest.mark.parametrize("kwargs,match", [
    ({"paths": 0}, "paths must be an integer >= 1, got 0"),
    ({"paths": 2.5}, "paths must be an integer >= 1, got 2.5"),
    ({"paths": True}, "paths must be an integer"),
    ({"horizon": -1.0}, "horizon must be positive"),
    ({"seed": -3}, "seed must be an integer >= 0"),
    ({"dt": 0.0}, "dt must be positive"),
    ({"burn_in": -1.0}, "burn_in must be >= 0"),
])
def test_bad_arguments_name_themselves(kwargs, match):
    with pytest.raises(rc.InvalidParameterError, match=match):
        simulate("complete:3", **{"paths": 5, "horizon": 1.0, "progress": False, **kwargs})


# --------------------------------------------------------------------------- CLI


def test_cli_json_keys_and_strict_json(capsys):
    code = main(["simulate", "--graph", "pcycle:11:2", "--paths", "30", "--horizon", "10", "--seed", "3", "--json"])
    assert code == 0
    out = strict_json(capsys.readouterr().out)
    assert out["graph"] == "pcycle:11:2"
    assert out["settings"]["paths"] == 30 and out["settings"]["seed"] == 3
    assert len(out["pairs"]) == 10
    pair = out["pairs"][0]
    for key in ("pair", "sigma_mc", "sigma_ci", "sigma_exact", "sigma_scheme", "var_mc", "cvar_mc", "evar_mc",
                "var_exact", "cvar_exact", "evar_exact", "var_ci", "evar_ci", "mean_mc", "tail"):
        assert key in pair
    assert len(pair["sigma_ci"]) == 2 and pair["sigma_ci"][0] < pair["sigma_mc"] < pair["sigma_ci"][1]
    assert pair["evar_exact"] == "inf"  # the ring: kappa < 1 (strict JSON spells inf as a string)
    assert {t["label"] for t in pair["tail"]} == {"d/c", "t_var", "t_cvar", "t_evar"}
    assert set(pair["tail"][0]) == {"label", "x", "p_mc", "p_ci", "p_gauss", "chernoff"}


def test_cli_text_table(capsys):
    assert main(["simulate", "--graph", "complete:3", "--paths", "20", "--horizon", "5"]) == 0
    text = capsys.readouterr().out
    assert "sigma_mc" in text and "sigma_exact" in text and "Chernoff" in text


@pytest.mark.parametrize("argv,match", [
    (["--dt", "0.003"], "dt must be tau/k"),
    (["--paths", "0"], "--paths must be an integer >= 1"),
    (["--paths", "many"], "--paths must be an integer"),
    (["--horizon", "-2"], "--horizon must be positive"),
    (["--dt", "0"], "--dt must be positive"),
    (["--burn-in", "-1"], "--burn-in must be >= 0"),
    (["--horizon", "nan"], "--horizon must be finite"),
    (["--graph", "complete:11", "--weights", "20"], "stability ceiling"),
    (["--graph", "wheel:5"], "graph"),
    (["--tau", "0"], "tau must be positive"),
])
def test_cli_bad_input_exits_2_with_one_line(argv, match, capsys):
    code, _, err = run_cli(capsys, *(["simulate", "--paths", "5", "--horizon", "1", *argv] if "--paths" not in argv
                                     else ["simulate", "--horizon", "1", *argv]))
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0] and match in lines[0]
    assert "Traceback" not in err


@pytest.mark.slow
def test_cli_console_script_never_prints_a_traceback():
    proc = subprocess.run([sys.executable, "-m", "netdesign.cli", "simulate", "--dt", "0.004"],
                          check=False, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr


def test_progress_bar_only_when_asked_or_on_a_terminal(capsys):
    simulate("complete:2", paths=20, horizon=2.0, seed=0, progress=True)
    assert "simulate [" in capsys.readouterr().err
    simulate("complete:2", paths=20, horizon=2.0, seed=0)  # stderr is captured here, not a terminal
    assert capsys.readouterr().err == ""


# --------------------------------------------------------------------------- memory and run-time guards


@pytest.mark.parametrize("argv,match", [
    (["--dt", "1e-9"], r"dt=1e-09 is tau/10000000, finer than tau/256.*use dt >= tau/256"),
    (["--paths", "100000000"], (r"100000000 paths .* needs about .* GiB, above the memory limit of 1 GiB; "
                               r"use at most about \d+ paths")),
    (["--method", "euler", "--dt", "1e-9"], r"finer than tau/256"),
])
def test_cli_refuses_what_does_not_fit(argv, match, capsys):
    assert main(["simulate", *argv]) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == "" and len(lines) == 1 and "error" in lines[0] and "Traceback" not in err
    assert re.search(match, lines[0]), lines[0]


def test_suggested_paths_fit():
    """The largest path count the refusal suggests is accepted by the planner (not run)."""
    from risk_core.simulation.monte_carlo import _plan

    p = rc.PlatoonParameters()
    with pytest.raises(rc.InvalidParameterError) as err:
        _plan("pcycle:11:4", p, paths=10**8, horizon=100.0, dt=None, burn_in=None, sample_interval=None,
              method="modal")
    fit = int(re.search(r"at most about (\d+) paths", str(err.value)).group(1))
    plan = _plan("pcycle:11:4", p, paths=fit, horizon=100.0, dt=None, burn_in=None, sample_interval=None,
                 method="modal")
    assert plan.seconds > 1000  # and it would say so up front


def test_raw_trajectories_refuse_what_does_not_fit():
    with pytest.raises(rc.InvalidParameterError, match="above the memory limit"):
        simulate_distances("pcycle:11:4", steps=10**9, paths=10)


def test_progress_prints_the_plan_and_estimate(capsys):
    simulate("complete:2", paths=20, horizon=2.0, seed=0, progress=True)
    err = capsys.readouterr().err
    assert "simulate: modal scheme, 20 paths x 2 time units" in err and "estimated run time about" in err


def test_unknown_method_is_an_error():
    with pytest.raises(rc.InvalidParameterError, match="method must be one of modal, euler, got 'rk4'"):
        simulate("complete:3", paths=5, horizon=1.0, progress=False, method="rk4")


# --- long runs: the estimate on every run, a refusal above the limit unless asked (issue 16) ---


@pytest.mark.parametrize("argv", [["--horizon", "1e9"], ["--burn-in", "1e9"], ["--tau", "1e-8"],
                                  ["--horizon", "1e6", "--time-limit", "10"]])
def test_simulate_refuses_a_run_estimated_beyond_the_limit(capsys, argv):
    """Estimates of days (hours above --time-limit) used to start anyway; now one error line before any step."""
    code = main(["simulate", *argv])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and err.count("\n") == 1, err
    assert re.match(r"netdesign: error: simulate: estimated run time about [0-9.]+ (days|h|years), above the limit of "
                    r"about \S+ \S+; pass --yes to run it anyway, or --time-limit SECONDS", err), err


def test_simulate_prints_its_estimate_when_not_on_a_terminal(capsys):
    code = main(["simulate", "--paths", "20", "--horizon", "10", "--time-limit", "600", "--json"])
    out, err = capsys.readouterr()
    assert code == 0 and json.loads(out)["settings"]["paths"] == 20
    assert re.fullmatch(r"netdesign: simulate: modal scheme, 20 paths x 10 time units .*; estimated run time about "
                        r"\S+ s\n", err), err


def test_simulate_max_seconds_in_python():
    with pytest.raises(rc.InvalidParameterError, match=r"estimated run time about .* days, above the limit of about "
                                                        r"1 s; raise max_seconds"):
        simulate("complete:3", horizon=1e9, max_seconds=1.0)
    seen = []
    r = simulate("complete:3", paths=20, horizon=5.0, on_plan=lambda line, s: seen.append((line, s)))
    assert r.paths == 20 and len(seen) == 1 and "estimated run time" in seen[0][0] and 0 < seen[0][1] < 60


def test_yes_and_time_limit_set_the_accepted_estimate():
    import argparse

    from netdesign.cli.common import run_time_limit
    from risk_core._validation import LONG_RUN_SECONDS

    def ns(**kw):
        return argparse.Namespace(**{"yes": False, "time_limit": None, **kw})

    assert LONG_RUN_SECONDS == 3600.0
    assert run_time_limit(ns()) == 3600.0 and run_time_limit(ns(time_limit=5.0)) == 5.0
    assert run_time_limit(ns(yes=True)) is None and run_time_limit(ns(yes=True, time_limit=5.0)) is None


def test_batches_shorter_than_the_slowest_time_constant_are_refused():
    """2 paths x 1 time unit of pcycle:11:4 (time constant 2.83) were cut into 10 batches of 0.1: the
    interval [73.1, 100.8] on sigma (g = 1000) missed the exact 400.25 by a factor 4."""
    with pytest.raises(rc.InvalidParameterError, match="10 batches of 0.1 time units, shorter than the slowest "
                                                       "time constant 2.83"):
        simulate("pcycle:11:4", paths=2, horizon=1.0, progress=False)
    t_const = -1.0 / rightmost_roots(rc.steady_state("pcycle:11:4").eigenvalues[1:], tau=0.01, beta=1 / 3).real.max()
    r = simulate("pcycle:11:4", paths=2, horizon=10 * 1.01 * t_const, seed=0, progress=False)  # batches of 1.01 t
    assert len(r.pairs) == 10
