"""How a renderer is chosen, checked and kept: the ``auto`` rule, the self-check that refuses
blank frames, the pin that a run's workers and its resume follow, and the mesh-file cache that
lets EGL draw the rooms."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

import semx
from semx.errors import SemxError
from semx.protocols import CameraIntrinsics, PluginContext
from semx.scenes import meshfiles, rendering
from semx.scenes import world as world_module

LLVMPIPE = "llvmpipe (LLVM 15.0.6, 256 bits)"


def _egl_loads() -> bool:
    return rendering.egl_device() is not None


needs_egl = pytest.mark.skipif(not _egl_loads(), reason="pybullet's EGL plugin does not load here")


# the rule ------------------------------------------------------------------------------------


@pytest.mark.parametrize("device, software", [
    (LLVMPIPE, True), ("softpipe", True), ("Mesa X11 swrast", True), ("Google SwiftShader", True),
    ("NVIDIA H100 80GB HBM3/PCIe/SSE2", False), ("AMD Radeon RX 6800 (radeonsi, navi21)", False), ("", False),
])
def test_software_rasterisers_are_told_from_gpus(device, software):
    assert rendering.is_software(device) is software


def test_auto_rule_uses_a_gpu_at_every_size_and_software_egl_from_320x240():
    assert rendering._auto_rule("NVIDIA A10G", 64, 48)[0] is True
    assert rendering._auto_rule(LLVMPIPE, 640, 480)[0] is True
    assert rendering._auto_rule(LLVMPIPE, 320, 240)[0] is True
    use, reason = rendering._auto_rule(LLVMPIPE, 319, 240)
    assert use is False and "slower below 76800 pixels" in reason


def test_the_pin_decides_what_auto_picks(monkeypatch):
    monkeypatch.setenv(rendering.PIN_VARIABLE, "tiny")
    client, choice, plugin = rendering.open_client("auto", 640, 480)
    rendering.disconnect(client)
    assert (choice.name, plugin) == ("tiny", -1) and "SEMX_RENDERER=tiny" in choice.reason
    monkeypatch.setenv(rendering.PIN_VARIABLE, "vulkan")
    with pytest.raises(SemxError, match="SEMX_RENDERER: must be tiny or egl, not 'vulkan'"):
        rendering.open_client("auto")


def test_pinned_sets_the_variable_for_the_block_and_leaves_a_users_own(monkeypatch):
    monkeypatch.delenv(rendering.PIN_VARIABLE, raising=False)
    with rendering.pinned("egl"):
        assert os.environ[rendering.PIN_VARIABLE] == "egl"
    assert rendering.PIN_VARIABLE not in os.environ
    monkeypatch.setenv(rendering.PIN_VARIABLE, "tiny")
    with rendering.pinned("egl"):
        assert os.environ[rendering.PIN_VARIABLE] == "tiny"
    with rendering.pinned(None):
        assert os.environ[rendering.PIN_VARIABLE] == "tiny"


# the self-check ------------------------------------------------------------------------------


def _blank_shell(monkeypatch) -> None:
    """Give EGL the shell as vertex lists again, which it does not draw (the bug the OBJ files fix)."""
    def vertex_lists(key, texture, light):
        kind, args = key
        return world_module.surface_mesh(*args) if kind == "surface" else world_module.walls_mesh(*args)

    monkeypatch.setattr(world_module, "shell_obj", vertex_lists)


@needs_egl
def test_a_renderer_that_draws_blank_frames_is_refused(monkeypatch):
    _blank_shell(monkeypatch)
    camera = CameraIntrinsics(width=320, height=240, fov_deg=90.0, height_m=1.5)
    with pytest.raises(SemxError, match=r"renderer 'egl' draws blank frames: \d+ % of a probe room's pixels"):
        world_module.BulletWorld(camera, "egl")


@needs_egl
def test_auto_falls_back_to_tinyrenderer_with_one_line(monkeypatch):
    _blank_shell(monkeypatch)
    monkeypatch.delenv(rendering.PIN_VARIABLE, raising=False)
    camera = CameraIntrinsics(width=320, height=240, fov_deg=90.0, height_m=1.5)
    world = world_module.BulletWorld(camera, "auto")
    try:
        assert world.renderer == "tiny" and world.mesh_files is False
        assert world.fallback is not None and "\n" not in world.fallback
        assert "failed its self-check" in world.fallback and "using TinyRenderer" in world.fallback
        assert world.self_check() is None  # and TinyRenderer draws the probe room
    finally:
        world.close()


@needs_egl
def test_a_run_with_blank_egl_frames_never_trains(monkeypatch, tmp_path, tiny_spec_dict):
    _blank_shell(monkeypatch)
    spec = dict(tiny_spec_dict, output_dir=str(tmp_path))
    spec["env"] = dict(spec["env"], width=320, height=240, renderer="egl")
    with pytest.raises(SemxError, match="draws blank frames"):
        semx.train(spec_from(spec), name="blank")
    assert not (tmp_path / "blank").exists()
    spec["env"]["renderer"] = "auto"
    notes: list[str] = []
    run = semx.train(spec_from(spec), name="fell-back", warn=notes.append)
    meta = json.loads((run.path / "metadata.json").read_text())
    assert meta["renderer"] == "tiny" and "failed its self-check" in meta["renderer_reason"]
    assert sum("failed its self-check" in n for n in notes) == 1


def spec_from(data: dict):
    from semx.spec import spec_from_mapping

    return spec_from_mapping(data)


# the pin of a run ----------------------------------------------------------------------------


@needs_egl
def test_a_run_records_its_renderer_and_its_workers_render_with_it(tmp_path, tiny_spec_dict, monkeypatch):
    monkeypatch.delenv(rendering.PIN_VARIABLE, raising=False)
    spec = dict(tiny_spec_dict, output_dir=str(tmp_path))
    spec["env"] = dict(spec["env"], width=320, height=240, renderer="auto", max_steps=8)
    spec["curriculum"] = [{"name": "only", "weights": {}, "steps": 16}]
    spec["train"] = {"env_workers": 2, "tensorboard": False}
    spec["agent"] = {"actor_hidden": [8], "critic_hidden": [8], "batch_size": 4, "learning_starts": 4}
    run = semx.train(spec_from(spec), name="two-workers")
    meta = json.loads((run.path / "metadata.json").read_text())
    assert meta["renderer"] == "egl"  # worker 0's, which the pin made follow the parent's choice
    assert meta["renderer_reason"].startswith("auto: software EGL") or meta["renderer_reason"].startswith("auto: GPU")
    assert rendering.PIN_VARIABLE not in os.environ  # the pin ends with the run
    assert rendering.PIN_REASON_VARIABLE not in os.environ


def test_a_resumed_run_keeps_the_renderer_it_started_with(tmp_path, tiny_spec_dict):
    from semx.training.run_training import renderer_pin

    spec = spec_from(dict(tiny_spec_dict, env=dict(tiny_spec_dict["env"], renderer="auto", width=640, height=480)))
    (tmp_path / "metadata.json").write_text(json.dumps({"renderer": "tiny", "renderer_reason": "auto: because"}))
    assert renderer_pin(spec, tmp_path) == ("tiny", "auto: because")  # whatever the rule would pick here now
    with rendering.pinned(*renderer_pin(spec, tmp_path)):
        client, choice, _ = rendering.open_client("auto", 640, 480)
        rendering.disconnect(client)
    assert (choice.name, choice.reason) == ("tiny", "auto: because")
    (tmp_path / "metadata.json").write_text(json.dumps({"renderer": "unity"}))
    now = rendering.resolve_auto(640, 480)
    assert renderer_pin(spec, tmp_path) == (now.name, now.reason)
    named = spec_from(dict(tiny_spec_dict, env=dict(tiny_spec_dict["env"], renderer="tiny")))
    assert renderer_pin(named, tmp_path) == (None, "")  # a spec that names its renderer needs no pin


# the mesh files ------------------------------------------------------------------------------


def test_mesh_files_are_written_once_per_geometry_and_texture(tmp_path, monkeypatch):
    monkeypatch.setenv("SEMX_CACHE_DIR", str(tmp_path))
    meshfiles.cache_dir.cache_clear()
    try:
        tex = world_module._path("wood_1")
        box = meshfiles.box_obj((0.5, 0.4, 0.3), tex)
        assert box.startswith(str(tmp_path / "meshes"))
        text = open(box).read()
        assert text.count("\nv ") == 24 and text.count("\nf ") == 12  # 4 corners per face: flat, own cell
        mtl = (tmp_path / "meshes" / text.split()[1]).read_text()
        assert "map_Kd tex-" in mtl and (tmp_path / "meshes" / mtl.split("map_Kd ")[1].strip()).is_file()
        mtime = os.stat(box).st_mtime_ns
        assert meshfiles.box_obj((0.5, 0.4, 0.3), tex) == box and os.stat(box).st_mtime_ns == mtime
        assert meshfiles.box_obj((0.5, 0.4, 0.3), world_module._path("wood_2")) != box
        for f in (tmp_path / "meshes").iterdir():  # a cache folder cleared while semx runs
            f.unlink()
        assert meshfiles.box_obj((0.5, 0.4, 0.3), tex) == box and os.path.getsize(box) == len(text)
        assert "map_Kd" in (tmp_path / "meshes" / text.split()[1]).read_text()
    finally:
        meshfiles.cache_dir.cache_clear()


def test_an_unwritable_cache_folder_falls_back_to_a_temporary_one(tmp_path, monkeypatch):
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    monkeypatch.setenv("SEMX_CACHE_DIR", str(blocked))
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocked))
    meshfiles.cache_dir.cache_clear()
    try:
        assert str(meshfiles.cache_dir()).startswith(os.path.realpath(os.path.dirname(meshfiles._candidates()[-1])))
    finally:
        meshfiles.cache_dir.cache_clear()


def test_box_faces_point_outwards():
    path = meshfiles.box_obj((1.0, 2.0, 3.0), world_module._path("wood_1"))
    lines = open(path).read().splitlines()
    verts = np.array([[float(x) for x in ln.split()[1:]] for ln in lines if ln.startswith("v ")])
    for ln in (ln for ln in lines if ln.startswith("f ")):
        a, b, c = (verts[int(t.split("/")[0]) - 1] for t in ln.split()[1:])
        normal = np.cross(b - a, c - a)
        assert np.dot(normal, (a + b + c) / 3) > 0  # the box is centred on the origin


@needs_egl
def test_randomised_textures_reach_egl_frames():
    from semx.scenes.rooms import RoomsParams, RoomsScene

    camera = CameraIntrinsics(width=160, height=120, fov_deg=90.0, height_m=1.5)
    scene = RoomsScene(RoomsParams(), PluginContext(camera=camera, extras={"renderer": "egl"}))
    try:
        scene.load("kitchen-01")
        frame = scene.reset(0)
        world = scene.world
        before = frame.rgb.copy()
        world.set_texture("walls", "wood_2")  # the walls are rebuilt from a file with the new texture
        after = scene.render_pose(scene.pose)
        shown = world.p.getVisualShapeData(world.structure["walls"], physicsClientId=world.client)[0][4].decode()
        assert open(shown.replace(".obj", ".mtl")).read().count("map_Kd") == 1
        assert np.abs(after.rgb.astype(int) - before.astype(int)).mean() > 1.0
        assert np.array_equal(after.seg, frame.seg) and np.allclose(after.depth, frame.depth, atol=1e-4)
    finally:
        scene.close()


@needs_egl
def test_egl_clients_are_replaced_after_a_few_room_builds_and_still_draw_the_same(monkeypatch):
    from semx.scenes.rooms import RoomsParams, RoomsScene

    monkeypatch.setattr(world_module, "EGL_BUILDS_PER_CLIENT", 2)
    fresh = []
    replace = world_module.BulletWorld._fresh_client
    monkeypatch.setattr(world_module.BulletWorld, "_fresh_client", lambda self: fresh.append(1) or replace(self))
    camera = CameraIntrinsics(width=160, height=120, fov_deg=90.0, height_m=1.5)
    scenes = {r: RoomsScene(RoomsParams(), PluginContext(camera=camera, extras={"renderer": r}))
              for r in ("tiny", "egl")}
    try:
        for room in ("kitchen-01", "bedroom-01", "bathroom-01", "kitchen-01", "living_room-01"):
            frames = {}
            for name, scene in scenes.items():
                scene.load(room)
                frames[name] = scene.reset(1)
            assert (frames["tiny"].seg == frames["egl"].seg).mean() > 0.99
            assert np.median(np.abs(frames["tiny"].depth - frames["egl"].depth)) < 0.01
        assert len(fresh) == 2  # builds 3 and 5 (the self-check's probe room was the first)
    finally:
        for scene in scenes.values():
            scene.close()


def test_evaluating_a_run_renders_as_the_run_did(tmp_path, tiny_spec_dict, monkeypatch):
    from semx.evaluation import evaluator

    monkeypatch.delenv(rendering.PIN_VARIABLE, raising=False)
    spec = spec_from(dict(tiny_spec_dict, env=dict(tiny_spec_dict["env"], renderer="auto", width=320, height=240)))
    seen: list[str] = []
    make_env = evaluator.make_env

    def recording(*args, **kwargs):
        env = make_env(*args, **kwargs)
        seen.append(env.renderer)
        return env

    monkeypatch.setattr(evaluator, "make_env", recording)
    for recorded in ("tiny", "egl") if _egl_loads() else ("tiny",):
        (tmp_path / "metadata.json").write_text(json.dumps({"renderer": recorded}))
        evaluator.evaluate(spec, run_dir=tmp_path, baselines=["random"], scenes="train", episodes=1, steps=2,
                           workers=0)
        assert seen[-1] == recorded
    assert rendering.PIN_VARIABLE not in os.environ
