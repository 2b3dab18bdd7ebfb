"""The stages batched over the runs (computed torque by one ``pin.rneaInParallel``, the FK
landmarks, the ground wrench and believed ZMP on the unchecked paths) keep a run's numbers
independent of its batch: a run alone equals the same run in a batch of 16, bit for bit."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from t2biped.control.joint import computed_torque
from t2biped.robot.model import landmarks, stance_model
from t2biped.sim import SimConfig, simulate, simulate_many
from t2biped.robot.zmp import _ground_wrench_unchecked, _wrench_constants, ground_wrench

SEEDS = list(range(16))


@pytest.mark.parametrize("controller, estimator, reading", [("t2flc", "srukf", "model"), ("ctc", "ekf", "state"),
                                                            ("pid", "none", "torque")])
def test_a_run_alone_equals_it_in_a_batch_of_16(controller: str, estimator: str, reading: str) -> None:
    config = SimConfig(controller=controller, estimator=estimator, process_noise_on=reading)
    batch = simulate_many(config, SEEDS)
    for seed in (0, 11):
        alone = simulate(config, seed)
        for name in alone.names:
            np.testing.assert_array_equal(batch[seed][name], alone[name], err_msg=name)
        assert repr(batch[seed].meta) == repr(alone.meta)


def test_unchecked_paths_equal_the_public_functions_bit_for_bit() -> None:
    model = stance_model()
    data = model.createData()
    rng = np.random.default_rng(3)
    constants = _wrench_constants(model)
    for _ in range(50):
        q, v, a = rng.standard_normal(6) * 0.4, rng.standard_normal(6), rng.standard_normal(6) * 5
        for got, want in zip(_ground_wrench_unchecked(model, data, q, v, a, constants),
                             ground_wrench(model, data, q, v, a)):
            assert np.array_equal(got, want)
        marks = landmarks(model, data, q)
        pin.forwardKinematics(model, data, q)
        for key, frame in (("swing_ankle", "swing_ankle"), ("swing_heel", "swing_heel"), ("swing_toe", "swing_toe")):
            fid = model.getFrameId(frame)
            pin.updateFramePlacement(model, data, fid)
            assert np.array_equal(data.oMf[fid].translation, marks[key]), key
        assert np.array_equal(data.oMi[model.getJointId("stance_hip")].translation, marks["hip"])
    # pin.rneaInParallel equals pin.rnea per state (what the batched computed torque relies on)
    pool = pin.ModelPool(model, 1)
    Q, V = rng.standard_normal((16, 6)), rng.standard_normal((16, 6))
    h = np.empty((16, 6))
    pin.rneaInParallel(1, pool, Q.T, V.T, np.zeros((6, 16)), h.T)
    for i in range(16):
        assert np.array_equal(h[i], pin.rnea(model, data, Q[i], V[i], np.zeros(6)))
        assert np.isfinite(computed_torque(model, data, Q[i], V[i], Q[i], V[i], V[i])).all()


def test_believed_zmp_of_the_batched_aba_equals_the_single_aba_one() -> None:
    """The believed ZMP's acceleration comes from one ``abaInParallel`` for the batch; recomputed
    here from the record (belief x_est, torque tau) with ``pin.aba`` per sample: the same ZMP to
    1e-12 m (the two ABAs differ by a few ulps), and the same validity flag."""
    from t2biped.loop.stages import believed_zmp

    model = stance_model()
    data = model.createData()
    rec = simulate_many(SimConfig(), [0, 5])[1]
    x_est, tau = rec["x_est"], rec["tau"]
    for k in range(0, x_est.shape[0], 4):
        a = pin.aba(model, data, x_est[k, :6], x_est[k, 6:], tau[k])
        point, valid = believed_zmp(model, data, x_est[k], a)
        np.testing.assert_allclose(rec["zmp_believed"][k], point, rtol=0, atol=1e-12)
        assert bool(rec["zmp_believed_valid"][k]) == valid
