"""Meshcat replay: the exported page holds the whole animation, in the right places,
and bad records, files and options get clear errors.

The page's commands are decoded here from scratch (regex, base64, msgpack),
not with t2biped.viz.offline, and link placements are checked against the
stance-rooted model's own forward kinematics, not against the floating
model the replay draws with.
"""

from __future__ import annotations

import argparse
import base64
import json
import re
import zipfile
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from t2biped.records.run_files import RunFileError, load_run, save_run
from t2biped.robot.model import stance_model
from t2biped.robot.params import DEFAULT_PARAMS
from t2biped.viz import (ReplayError, add_replay_parser, embedded_commands, export_html,
                         offline_visualizer, render_html, replay, replay_main)
from t2biped.viz.cli import main as replay_cli
from t2biped.viz.demo import demo_record

N, DT = 41, 0.025
LINKS = ("trunk", "l_thigh", "l_shank", "l_foot", "r_thigh", "r_shank", "r_foot")
MARKERS = ("zmp_true", "zmp_believed", "trunk_com", "trunk_reference")


def decode_page(text: str) -> list[dict]:
    match = re.search(r'<script type="application/json" id="t2biped-commands">(.*?)</script>', text, re.S)
    assert match, "no embedded command list in the page"
    return [umsgpack.unpackb(base64.b64decode(blob)) for blob in json.loads(match.group(1))]


def clips_of(commands: list[dict]) -> dict[str, dict]:
    animations = [c for c in commands if c["type"] == "set_animation"]
    assert len(animations) == 1
    return {a["path"]: a["clip"] for a in animations[0]["animations"]}


def expected_clip_paths(label: str) -> set[str]:
    base = f"/t2biped/{label}"
    return ({f"{base}/{robot}/{link}" for robot in ("true", "estimate") for link in LINKS}
            | {f"{base}/{marker}" for marker in MARKERS})


def track(clip: dict, name: str) -> np.ndarray:
    (found,) = [t for t in clip["tracks"] if t["name"] == "." + name]
    return np.array([key["value"] for key in found["keys"]])


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    """A record with a drifting estimate, through save_run/load_run."""
    path = tmp_path_factory.mktemp("runs") / "sway.npz"
    save_run(demo_record(N, DT, drift=0.02, seed=3, estimate_offset=[0.05, 0, 0, 0, 0, 0]), path)
    return path


@pytest.fixture(scope="module")
def record(run_file):
    return load_run(run_file)


@pytest.fixture(scope="module")
def page(record, tmp_path_factory):
    out = export_html(record, tmp_path_factory.mktemp("html") / "replay.html", speed=0.5)
    return out.read_text(encoding="utf-8")


def test_page_holds_every_frame_of_every_track(page):
    clips = clips_of(decode_page(page))
    assert set(clips) == expected_clip_paths("run")
    for path, clip in clips.items():
        # speed 0.5: one frame per sample at half the real rate.
        assert clip["fps"] == pytest.approx(0.5 / DT), path
        assert sorted((t["name"], t["type"]) for t in clip["tracks"]) == [
            (".position", "vector3"), (".quaternion", "quaternion")], path
        for t in clip["tracks"]:
            times = [key["time"] for key in t["keys"]]
            assert times == pytest.approx(list(range(N))), (path, t["name"])
        q = track(clip, "quaternion")
        assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
    # Every link of both robots has its box, and the estimate is translucent.
    objects = {c["path"]: c["object"] for c in decode_page(page) if c["type"] == "set_object"}
    for robot, opaque in (("true", True), ("estimate", False)):
        boxes = [o for p, o in objects.items() if p.startswith(f"/t2biped/run/{robot}/")]
        assert len(boxes) == len(LINKS)
        for obj in boxes:
            assert obj["geometries"][0]["type"] == "BoxGeometry"
            material = obj["materials"][0]
            assert material["transparent"] is (not opaque)
            assert (material["opacity"] == 1.0) is opaque


def test_links_are_where_the_stance_model_puts_them(page, record):
    clips = clips_of(decode_page(page))
    model = stance_model(DEFAULT_PARAMS)
    data = model.createData()
    trunk_joint = model.getJointId("stance_hip")
    # Both chains put the foot frames on the ankle axis (the stance chain's
    # shank and thigh frames sit on their distal joints instead).
    feet = {"l_foot": "stance_foot", "r_foot": "swing_foot"}
    for robot, x in (("true", record.x_true), ("estimate", record.x_est)):
        base = f"/t2biped/run/{robot}"
        trunk_pos = track(clips[f"{base}/trunk"], "position")
        trunk_quat = track(clips[f"{base}/trunk"], "quaternion")
        for k in range(0, N, 5):
            pin.framesForwardKinematics(model, data, x[k, :6])
            oMt = data.oMi[trunk_joint]
            assert np.allclose(trunk_pos[k], oMt.translation, atol=1e-9)
            x_, y_, z_, w_ = trunk_quat[k]
            assert np.allclose(pin.Quaternion(w_, x_, y_, z_).matrix(), oMt.rotation, atol=1e-9)
            for link, frame in feet.items():
                expected = data.oMf[model.getFrameId(frame)].translation
                assert np.allclose(track(clips[f"{base}/{link}"], "position")[k], expected, atol=1e-9)
        # The stance foot does not move: it is the world's anchor.
        foot = track(clips[f"{base}/l_foot"], "position")
        assert np.allclose(foot, [0.0, DEFAULT_PARAMS.hip_half_width, DEFAULT_PARAMS.ankle_height])
    # ZMP pins on the stance sole's centre line, x from the record.
    for name, zmp in (("zmp_true", record.zmp_true), ("zmp_believed", record.zmp_believed)):
        pos = track(clips[f"/t2biped/run/{name}"], "position")
        assert np.allclose(pos[:, 0], zmp[:, 0])
        assert np.allclose(pos[:, 1], DEFAULT_PARAMS.hip_half_width)
        assert np.allclose(pos[:, 2], 0.0)
    ref = track(clips["/t2biped/run/trunk_reference"], "position")
    assert np.allclose(ref[:, 0], record.trunk_target)
    # The estimate really differs from the truth (else the test proves little).
    assert not np.allclose(track(clips["/t2biped/run/true/trunk"], "position"),
                           track(clips["/t2biped/run/estimate/trunk"], "position"), atol=1e-3)


def test_page_is_standalone(page):
    assert not re.search(r'(src|href)\s*=\s*["\']https?://', page)
    assert "MeshCat.Viewer" in page and len(page) > 500_000  # meshcat's bundle is inlined
    # The package's own decoder agrees with this file's.
    assert embedded_commands(page) == decode_page(page)


def test_compare_puts_runs_side_by_side(record, tmp_path):
    other = demo_record(N, DT, drift=0.0, seed=9)
    text = render_html([record, other], labels=["a", "b"], offset=0.3)
    commands = decode_page(text)
    clips = clips_of(commands)
    assert set(clips) == expected_clip_paths("a") | expected_clip_paths("b")
    offsets = {c["path"]: np.array(c["matrix"]).reshape(4, 4).T[:3, 3]
               for c in commands if c["type"] == "set_transform" and c["path"] in ("/t2biped/a", "/t2biped/b")}
    assert np.allclose(offsets["/t2biped/a"], [0, 0, 0])
    assert np.allclose(offsets["/t2biped/b"], [0, 0.3, 0])


@pytest.mark.parametrize("speed", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_speed_is_refused(record, speed):
    with pytest.raises(ReplayError, match="speed"):
        render_html(record, speed=speed)


def test_offline_visualizer_and_replaying_again(record):
    vis = offline_visualizer()
    assert replay(record, vis=vis) is vis
    first = embedded_commands(vis.static_html())
    replay(record, vis=vis, speed=2.0)  # replaces the scene, does not stack a second one
    second = embedded_commands(vis.static_html())
    assert len(first) == len(second)
    assert np.allclose([c["fps"] for c in clips_of(second).values()], 2.0 / DT)


# --- bad input ----------------------------------------------------------------

def _rewrite_header(path, **changes):
    """Copy of a run file with header keys changed (what another version would write)."""
    with zipfile.ZipFile(path) as zf:
        members = {name: zf.read(name) for name in zf.namelist()}
    import io as _io
    raw = np.load(_io.BytesIO(members["__header__.npy"]))
    header = json.loads(raw.tobytes().decode())
    header.update(changes)
    buf = _io.BytesIO()
    np.lib.format.write_array(buf, np.frombuffer(json.dumps(header).encode(), np.uint8))
    members["__header__.npy"] = buf.getvalue()
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)


@pytest.fixture
def bad_files(tmp_path, run_file):
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"PK\x03\x04 this is not a zip archive at all")
    future = tmp_path / "future.npz"
    future.write_bytes(run_file.read_bytes())
    _rewrite_header(future, schema_version=99)
    return {"missing": tmp_path / "nope.npz", "corrupt": corrupt, "future": future}


@pytest.mark.parametrize("kind, message", [
    ("missing", "does not exist"), ("corrupt", "corrupt"), ("future", "schema version 99")])
def test_bad_run_files_give_clear_errors(bad_files, kind, message, tmp_path, capsys):
    path = bad_files[kind]
    with pytest.raises(RunFileError, match=message):
        replay(path, vis=offline_visualizer())
    # On the command line: one line on stderr naming the file, status 2.
    status = replay_cli([str(path), "--html", str(tmp_path / "out.html")])
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1 and str(path) in err and message in err
    assert "Traceback" not in err
    assert not (tmp_path / "out.html").exists()


def _duck(**arrays):
    good = {name: getattr(demo_record(5, DT), name) for name in ("t", "x_true", "x_est", "zmp_true", "zmp_believed")}
    good.update(arrays)
    return SimpleNamespace(arrays=good, config={"dt": DT}, meta={})


@pytest.mark.parametrize("arrays, message", [
    ({"x_true": np.zeros((5, 6))}, "'x_true' has shape \\(5, 6\\)"),
    ({"x_est": np.full((5, 12), np.nan)}, "'x_est' has non-finite"),
    ({"zmp_true": None}, "no array 'zmp_true'"),
    ({"trunk_target": np.zeros(4)}, "'trunk_target' has shape"),
])
def test_bad_records_name_the_array(arrays, message):
    record = _duck(**arrays)
    if arrays.get("zmp_true", 0) is None:
        del record.arrays["zmp_true"]
    with pytest.raises(ReplayError, match=message):
        replay(record, vis=offline_visualizer())


# --- command line ---------------------------------------------------------------

def test_cli_writes_pages(run_file, tmp_path, capsys):
    out = tmp_path / "one.html"
    assert replay_cli([str(run_file), "--html", str(out), "--speed", "0.25"]) == 0
    clips = clips_of(decode_page(out.read_text()))
    assert set(clips) == expected_clip_paths("sway")
    assert np.allclose([c["fps"] for c in clips.values()], 0.25 / DT)
    both = tmp_path / "both.html"
    assert replay_cli(["--compare", str(run_file), str(run_file), "--html", str(both)]) == 0
    assert set(clips_of(decode_page(both.read_text()))) == expected_clip_paths("sway") | expected_clip_paths("sway_2")
    assert "wrote" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    ([], "no run to replay"),
    (["{run}", "--compare", "{run}", "{run}"], "not both"),
    (["{run}", "--html", "{tmp}/x.html", "--port", "7000"], "--port"),
    (["{run}", "--offset", "0.2", "--html", "{tmp}/x.html"], "--compare only"),
    (["{run}", "--html", "{tmp}/no/such/dir/x.html"], "does not exist"),
    (["{run}", "--speed", "0", "--html", "{tmp}/x.html"], "--speed"),
])
def test_cli_mistakes_exit_2(args, message, run_file, tmp_path, capsys):
    argv = [a.format(run=run_file, tmp=tmp_path) for a in args]
    assert replay_cli(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_add_replay_parser_registers_the_command():
    parser = argparse.ArgumentParser(prog="t2biped")
    sub = parser.add_subparsers(dest="command", required=True)
    add_replay_parser(sub)
    args = parser.parse_args(["replay", "run.npz", "--speed", "0.5", "--port", "7100", "--open"])
    assert args.func is replay_main
    assert (str(args.run_file), args.speed, args.port, args.open_browser) == ("run.npz", 0.5, 7100, True)
    args = parser.parse_args(["replay", "--compare", "a.npz", "b.npz", "--html", "o.html"])
    assert [str(p) for p in args.compare] == ["a.npz", "b.npz"] and str(args.html) == "o.html"


def test_main_cli_replay_when_wired(run_file, tmp_path):
    """`t2biped replay` through the main CLI, once it registers add_replay_parser."""
    from t2biped.cli import build_parser, main

    (sub,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    if "replay" not in sub.choices:
        pytest.skip("t2biped.cli does not register `replay` yet (add_replay_parser(sub))")
    out = tmp_path / "main.html"
    assert main(["replay", str(run_file), "--html", str(out)]) == 0
    assert set(clips_of(decode_page(out.read_text()))) == expected_clip_paths("sway")
    assert main(["replay", str(tmp_path / "missing.npz"), "--html", str(out)]) == 2
