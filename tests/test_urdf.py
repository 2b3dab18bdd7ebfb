import io
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from t2biped.errors import ParameterError, URDFError
from t2biped.robot.model import load_urdf
from t2biped.robot.params import BipedParams
from t2biped.robot.urdf import URDF_FILES, generate, write_all

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("root", ["trunk", "stance"])
def test_committed_urdf_equals_generator(root):
    committed = (REPO / "urdf" / URDF_FILES[root]).read_text()
    assert committed == generate(root=root), "run `t2biped urdf` to regenerate urdf/"


@pytest.mark.parametrize("root", ["trunk", "stance"])
def test_urdf_valid_in_yourdfpy_and_pinocchio(root):
    text = generate(root=root)
    robot = yourdfpy.URDF.load(io.StringIO(text))
    assert robot.validate()
    assert len(robot.actuated_joint_names) == 6
    assert all(robot.joint_map[j].type == "revolute" for j in robot.actuated_joint_names)
    assert all(np.allclose(robot.joint_map[j].axis, [0, 1, 0]) for j in robot.actuated_joint_names)
    model = load_urdf(text)
    assert model.nq == 6
    prefixes = ("l", "r") if root == "trunk" else ("stance", "swing")
    for side in prefixes:
        for mark in ("heel", "toe"):
            assert model.existFrame(f"{side}_{mark}")
    links = {link.name for link in robot.robot.links}
    for name in ("trunk", f"{prefixes[0]}_thigh", f"{prefixes[1]}_shank", f"{prefixes[1]}_foot"):
        assert name in links
        if name != "ground":
            link = robot.link_map[name]
            assert link.inertial is not None and link.visuals and link.collisions


def test_write_all_and_params_flow_through(tmp_path):
    paths = write_all(tmp_path, BipedParams(trunk_mass=2.0, toe_length=0.09))
    assert [p.name for p in paths] == ["biped7.urdf", "biped7_stance.urdf", "biped7_mujoco.xml"]
    model = load_urdf(paths[0])
    assert np.isclose(model.inertias[0].mass, 2.0)  # trunk welded to the universe when loaded fixed
    toe = model.frames[model.getFrameId("l_toe")].placement.translation
    assert np.isclose(toe[0], 0.09)
    assert not list(tmp_path.glob("*.tmp"))


def test_generate_rejects_bad_arguments():
    with pytest.raises(ParameterError, match="root"):
        generate(root="pelvis")
    with pytest.raises(ParameterError, match="BipedParams"):
        generate(params={"trunk_mass": 1.0})


@pytest.mark.parametrize("text, message", [
    ("this is not xml", "well-formed"),
    ("<robot name='x'><link name='a'></robot>", "well-formed"),
    ("<model name='x'><link name='a'/></model>", "<robot>"),
    ("<robot name='x'></robot>", "link"),
])
def test_malformed_urdf_gives_clear_error(text, message, tmp_path):
    with pytest.raises(URDFError, match=message):
        load_urdf(text if text.startswith("<") else _write(tmp_path, text))


def test_dangling_joint_is_an_error_not_a_crash():
    text = ("<robot name='x'><link name='a'/><joint name='j' type='revolute'>"
            "<parent link='a'/><child link='missing'/><axis xyz='0 1 0'/>"
            "<limit lower='0' upper='1' effort='1' velocity='1'/></joint></robot>")
    with pytest.raises(URDFError):
        load_urdf(text)


def test_missing_file(tmp_path):
    with pytest.raises(URDFError, match="not found"):
        load_urdf(tmp_path / "nope.urdf")


def _write(tmp_path, text):
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    return path
