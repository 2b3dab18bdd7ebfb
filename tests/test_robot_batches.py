"""The robot's batch computations against Pinocchio's per-state ones: the ground wrench
(:mod:`t2biped.robot.ground_batch`) against the centroidal one, the frame positions
(:mod:`t2biped.robot.frames_batch`) against forward kinematics.

RNEA on the model put on a free base and the centroidal momentum rate are two algorithms for
one wrench: they agree to rounding. Checked on the biped (nominal and under model error) and
on Pinocchio's sample manipulator (any fixed-base model), and the ZMPs against the paper's
link-by-link sum.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from t2biped.robot.ground_batch import GroundWrenchBatch, free_base_model
from t2biped.robot.model import stance_model
from t2biped.robot.params import BipedParams
from t2biped.robot.uncertainty import plant_params_for_seed
from t2biped.robot.zmp import ground_wrench, zmp_link_sum

pytestmark = pytest.mark.skipif(not GroundWrenchBatch.available, reason="needs pin.rneaInParallel")


def _models():
    return [stance_model(), stance_model(plant_params_for_seed(BipedParams(), 0.2, 0.0, 3)),
            pin.buildSampleModelManipulator()]


@pytest.mark.parametrize("model", _models(), ids=["biped", "biped-model-error", "manipulator"])
def test_batched_wrench_equals_the_centroidal_one(model):
    rng = np.random.default_rng(4)
    N = 20
    q = np.array([pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq)) for _ in range(N)])
    v, a = rng.normal(0, 2, (N, model.nv)), rng.normal(0, 20, (N, model.nv))
    force, moment = GroundWrenchBatch(model)(q, v, a)
    data = model.createData()
    for i in range(N):
        f, m = ground_wrench(model, data, q[i], v[i], a[i])
        scale = max(np.abs(f).max(), np.abs(m).max())
        assert np.abs(force[i] - f).max() <= 1e-13 * scale and np.abs(moment[i] - m).max() <= 1e-13 * scale


def test_batched_zmp_equals_the_link_sum_and_marks_a_pull():
    model = stance_model()
    data = model.createData()
    rng = np.random.default_rng(5)
    q = rng.uniform(-0.4, 0.4, (8, 6))
    v, a = rng.normal(0, 0.5, (8, 6)), rng.normal(0, 2, (8, 6))
    a[3] = -400.0  # a downward lunge: the ground would have to pull
    force, point, valid = GroundWrenchBatch(model).points(q, v, a)
    assert not valid[3] and np.isnan(point[3]).all()
    for i in np.flatnonzero(valid):
        assert np.allclose(point[i], zmp_link_sum(model, data, q[i], v[i], a[i]), rtol=0, atol=1e-12)


def test_free_base_model_keeps_joints_bodies_and_mass():
    model = stance_model()
    ext = free_base_model(model)
    assert ext.njoints == model.njoints + 1 and ext.nv == model.nv + 6
    assert [ext.names[j + 1] for j in range(1, model.njoints)] == list(model.names)[1:]
    assert sum(i.mass for i in ext.inertias) == pytest.approx(sum(i.mass for i in model.inertias), rel=1e-15)


@pytest.mark.parametrize("model", [stance_model(), pin.buildSampleModelManipulator()], ids=["biped", "manipulator"])
def test_frame_positions_equal_pinocchios_forward_kinematics(model):
    from t2biped.robot.frames_batch import FramePositions

    names = [model.frames[i].name for i in range(model.nframes) if model.frames[i].parentJoint > 0]
    rng = np.random.default_rng(6)
    q = rng.uniform(-2.0, 2.0, (25, model.nq))
    positions = FramePositions(model, names).positions(q)
    data = model.createData()
    for i in range(25):
        pin.forwardKinematics(model, data, q[i])
        pin.updateFramePlacements(model, data)
        for n, name in enumerate(names):
            assert np.abs(positions[i, n] - data.oMf[model.getFrameId(name)].translation).max() <= 1e-14


def test_frame_positions_name_what_they_cannot_do():
    from t2biped.errors import ParameterError
    from t2biped.robot.frames_batch import FramePositions

    with pytest.raises(ParameterError, match="no frame 'nose'"):
        FramePositions(stance_model(), ["nose"])
    free = pin.buildSampleModelHumanoid()  # a free-flyer root
    with pytest.raises(ParameterError, match="JointModelFreeFlyer"):
        FramePositions(free, [free.frames[free.nframes - 1].name])
