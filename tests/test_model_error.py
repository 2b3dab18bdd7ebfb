"""Model error on the plant: nominal at zero width, each run its own plant from its seed."""

import numpy as np
import pytest

from t2biped.errors import ParameterError
from t2biped.robot.model import stance_model
from t2biped.sim import SimConfig, simulate, simulate_many, summarize
from t2biped.robot.uncertainty import plant_params_for_seed
from t2biped.robot.zmp import zmp


def test_zero_width_is_the_nominal_run_bit_for_bit():
    base = SimConfig(preset="calibrated", process_noise_on="torque")
    zero = SimConfig(preset="calibrated", process_noise_on="torque", model_error=0.0, payload=0.0)
    a, b = simulate(base, 2), simulate(zero, 2)
    for name in a.names:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_each_run_has_its_plant_and_the_true_zmp_is_the_plants():
    config = SimConfig(preset="calibrated", process_noise=0, measurement_noise=0, model_error=0.2, payload=0.1)
    assert not config.deterministic
    recs = simulate_many(config, [0, 1])
    assert summarize(recs[0])["mzsm"] != summarize(recs[1])["mzsm"]
    for seed, rec in zip([0, 1], recs):
        plant = stance_model(plant_params_for_seed(config.biped, 0.2, 0.1, seed))
        data = plant.createData()
        for k in (5, 20):
            x = rec["x_true"][k]
            np.testing.assert_allclose(rec["zmp_true"][k], zmp(plant, data, x[:6], x[6:], rec["a_true"][k]),
                                       atol=1e-12)
        # ... and not the nominal model's
        nominal = stance_model()
        x = rec["x_true"][20]
        assert abs(zmp(nominal, nominal.createData(), x[:6], x[6:], rec["a_true"][20])[0]
                   - rec["zmp_true"][20, 0]) > 1e-5
    # lockstep with other seeds leaves a run's plant alone
    alone = simulate(config, 1)
    np.testing.assert_array_equal(alone["x_true"], recs[1]["x_true"])


def test_noise_draws_do_not_depend_on_the_model_error():
    a = simulate(SimConfig(preset="calibrated"), 3)
    b = simulate(SimConfig(preset="calibrated", model_error=0.15), 3)
    np.testing.assert_array_equal(a["y_meas"][0] - a["x_true"][0], b["y_meas"][0] - b["x_true"][0])


@pytest.mark.parametrize("kwargs", [{"model_error": 1.0}, {"model_error": -0.1}, {"payload": -1.0},
                                    {"model_error": 0.1, "plant": "mujoco"}])
def test_bad_model_error_names_the_field(kwargs):
    with pytest.raises(ParameterError, match="model_error|payload"):
        SimConfig(**kwargs)
