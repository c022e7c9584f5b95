"""The learned USBL noise (autonomy/usbl_noise.py): fix residuals against the DVL's dead reckoning, the
heteroscedastic GP fitted on them in a background job, and `learned_sigma` handed to the navigation filter, where it
sets the covariance of the next USBL fix."""

import math

import numpy as np
import pytest

from autonomy.estimator import Estimator, EstimatorConfig
from autonomy.tasks.jobs import JobResult
from autonomy.usbl_noise import COLLECT_AFTER_TICKS, MIN_PAIRS, LearnedUsblNoise, e_step_std_bias


class InlineJobs:
    """The JobRunner's interface, run in this process (the mechanism, not the process hand-off)."""

    def __init__(self):
        self.submitted = 0

    def submit(self, name, fn, payload):
        self.submitted += 1
        return fn(payload)

    def ready(self, job, fixed_tick=False):
        return fixed_tick

    def result(self, job):
        return JobResult("inline", value=job)


def linear_sigma(r):
    return math.sqrt(0.1 ** 2 + (0.01 * r) ** 2)  # the simulator's SIM_USBL_MODEL 1 at its defaults


def fly_straight(stage: LearnedUsblNoise, est: Estimator, seconds: int, rng, speed=0.5, dvl_hz=5, t0=0):
    """North at `speed` from the beacon, heading 0: DVL displacements at dvl_hz, a linear-noise fix every second."""
    for k in range(t0 * dvl_hz + 1, (t0 + seconds) * dvl_hz + 1):
        t = k / dvl_hz
        stage.dvl(t, (speed / dvl_hz, 0.0, 0.0))
        if k % dvl_hz == 0:
            n = speed * t
            stage.fix(t, np.array([n, 0.0, 2.0]) + linear_sigma(math.hypot(n, 2.0)) * rng.standard_normal(3))
            stage.tick(t)


def test_residual_pairs_fit_the_range_dependence_and_reach_the_filter():
    est = Estimator(EstimatorConfig(usbl_model="learned"))
    jobs = InlineJobs()
    curves = []
    stage = LearnedUsblNoise(est, jobs, record=curves.append)
    rng = np.random.default_rng(0)
    fly_straight(stage, est, 200, rng)  # 0 .. 100 m from the beacon
    assert stage.pairs >= 190 and jobs.submitted >= 2 and stage.fits >= 2
    assert est.learned_sigma is not None and len(curves) == stage.fits
    near, far = est.learned_sigma(np.array([5.0, 0.0, 2.0])), est.learned_sigma(np.array([60.0, 0.0, 2.0]))
    # the truth is 0.11 m and 0.61 m (the last fit saw 0 .. 75 m): the GP has the growth with range, within 1.3x
    # (the GP's own noise std, before the E-step's bias is divided out, was 0.67x the truth at 60 m)
    assert 0.11 / 1.3 < near < 0.11 * 1.3 and 0.61 / 1.3 < far < 0.61 * 1.3, (near, far)
    assert curves[-1]["pairs"] > curves[0]["pairs"]  # refitted as the pairs came in


def test_the_first_fit_waits_for_enough_pairs_and_is_taken_at_its_fixed_tick():
    est = Estimator(EstimatorConfig(usbl_model="learned"))
    jobs = InlineJobs()
    stage = LearnedUsblNoise(est, jobs)
    rng = np.random.default_rng(1)
    fly_straight(stage, est, MIN_PAIRS, rng)  # MIN_PAIRS fixes: one pair fewer
    assert stage.pairs == MIN_PAIRS - 1 and jobs.submitted == 0
    fly_straight(stage, est, 1, rng, t0=MIN_PAIRS)
    assert jobs.submitted == 1 and est.learned_sigma is None
    for k in range(1, COLLECT_AFTER_TICKS + 1):
        assert est.learned_sigma is None
        stage.tick(MIN_PAIRS + 1.0 * k)
    assert est.learned_sigma is not None and stage.fits == 1


def test_learned_sigma_sets_the_usbl_covariance():
    def filter_after_fix(learned):
        est = Estimator(EstimatorConfig(usbl_model="learned"))
        est.learned_sigma = learned
        for k in range(20):
            est.heading(0.1 * k, 0.0)
            est.dvl(0.1 * k, (0.0, 0.0, 0.0), 0.1)
        est.usbl(2.1, (3.0, 4.0, 2.0), measured_at=2.0)
        return est, est._events[-1][2]

    est0, m0 = filter_after_fix(None)
    est1, m1 = filter_after_fix(lambda pos: 0.1 + 0.01 * float(np.linalg.norm(pos)))
    assert np.allclose(m0.sigma, EstimatorConfig().constant_sigma)  # before a fit: the constant fallback
    assert 0.1 <= m1.sigma[0] < 0.2  # the learned model at the filter's position (near the beacon)
    assert m1.sigma[0] < m0.sigma[0]
    assert est1.position_std() < est0.position_std()  # the tighter fix tightens the filter
    assert est0.last_usbl[0] == 2.0 and np.allclose(est0.last_usbl[1], (3.0, 4.0, 2.0))


def test_validation_refuses_learned_with_one_line_until_it_beats_a_misconfigured_model(tmp_path):
    from autonomy.mission import MissionError, load_mission

    task = "tasks:\n  - {kind: goto, n: 5, e: 0, depth: 2}\n"
    refused = tmp_path / "refused.yaml"
    refused.write_text("name: x\nestimator: {usbl_model: learned}\n" + task)
    with pytest.raises(MissionError) as err:
        load_mission(str(refused))
    assert "estimator.usbl_model" in str(err.value) and "experimental_learned" in str(err.value)
    assert "\n" not in str(err.value)
    flown = tmp_path / "flown.yaml"
    flown.write_text("name: x\nestimator: {usbl_model: learned, experimental_learned: true}\n" + task)
    assert load_mission(str(flown)).estimator == {"usbl_model": "learned"}


def test_the_e_step_bias_is_the_fixed_point_of_the_analytic_e_step_and_is_divided_out():
    """(6.8) on a Gaussian residual of variance 1 with f known: z = log(0.5 (u^2 + exp(z))) settles at
    exp(z) = v, sqrt(v) = e_step_std_bias(); iterated here on 10^6 seeded draws (Monte Carlo: 1e-3), and the sigma
    the filter is handed is the GP's noise std over it."""
    u2 = np.random.default_rng(0).standard_normal(1_000_000) ** 2
    v = 1.0
    for _ in range(60):
        v = float(np.exp(np.mean(np.log(0.5 * (u2 + v)))))
    assert abs(math.sqrt(v) - e_step_std_bias()) < 1e-3 and 0.80 < e_step_std_bias() < 0.82
    est = Estimator(EstimatorConfig(usbl_model="learned"))
    curves = []
    stage = LearnedUsblNoise(est, InlineJobs(), record=curves.append)
    fly_straight(stage, est, 40, np.random.default_rng(1))
    assert stage.fits == 1
    pos = np.array([12.0, 0.0, 2.0])
    gp_std = float(stage.model.noise_std(np.array([[np.linalg.norm(pos)]]))[0, 0])
    assert est.learned_sigma(pos) == pytest.approx(gp_std / e_step_std_bias(), rel=1e-12)
    assert curves[0]["sigma_m"] == pytest.approx([g / e_step_std_bias() for g in curves[0]["gp_noise_std_m"]])
    # beyond the largest range the fit was trained on (~20 m here) the filter gets the configured fallback, not the
    # noise GP's reversion to the near ranges' typical noise
    reach = curves[0]["max_range_m"]
    assert 15.0 < reach < 25.0
    assert est.learned_sigma(np.array([reach + 5.0, 0.0, 0.0])) == est.cfg.constant_sigma
