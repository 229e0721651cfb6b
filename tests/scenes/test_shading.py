"""The EGL shell and boxes shaded as TinyRenderer shades them (semx.scenes.shading, meshfiles)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semx.protocols import CameraIntrinsics, PluginContext
from semx.scenes import meshfiles, rendering, shading
from semx.scenes.bodies import _path


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


@pytest.mark.parametrize("seed", range(5))
def test_egl_normal_gives_tinyrenderers_brightness_under_egls_model(seed):
    rng = np.random.default_rng(seed)
    for _ in range(200):
        n, light = tuple(rng.normal(size=3)), tuple(rng.normal(size=3))
        shaded = shading.egl_normal(n, light)
        assert math.isclose(float(np.linalg.norm(shaded)), 1.0, abs_tol=1e-9)
        assert shading.egl_shade(shaded, light) == pytest.approx(shading.tiny_shade(n, light), abs=1e-9)
        # the shading normal stays in the plane of the true normal and the light
        assert abs(float(np.dot(np.cross(_unit(n), _unit(light)), shaded))) < 1e-9


def test_egl_normal_of_a_normal_along_the_light():
    for light in ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.3, -0.2, 0.9)):
        for sign in (1.0, -1.0):
            n = tuple(sign * v for v in light)
            assert shading.egl_shade(shading.egl_normal(n, light), light) == pytest.approx(shading.tiny_shade(n, light))


def test_a_box_file_looks_in_tinyrenderer_as_geom_box_does():
    """Same corners, normals and texture cells: the OBJ box and pybullet's own textured box give
    the same pixels in TinyRenderer, from every side (so the EGL box shows what it shows)."""
    p = rendering.import_pybullet()
    c = p.connect(p.DIRECT)
    try:
        tex = _path("wood_1")
        dims = (0.8, 0.5, 0.3)
        builtin = p.createVisualShape(p.GEOM_BOX, halfExtents=[d / 2 for d in dims], physicsClientId=c)
        from_file = p.createVisualShape(p.GEOM_MESH, fileName=meshfiles.box_obj(dims, tex), physicsClientId=c)
        images = []
        for vis, retexture in ((builtin, True), (from_file, False)):
            body = p.createMultiBody(0, -1, vis, physicsClientId=c)
            if retexture:
                p.changeVisualShape(body, -1, textureUniqueId=p.loadTexture(tex, physicsClientId=c), physicsClientId=c)
            shots = []
            for eye in ((1.2, -1.0, 0.8), (-1.0, 1.1, -0.7), (0.3, 0.2, 1.5), (-1.3, -0.4, 0.2)):
                view = p.computeViewMatrix(eye, [0, 0, 0], [0, 0, 1], physicsClientId=c)
                proj = p.computeProjectionMatrixFOV(60, 1, 0.05, 10, physicsClientId=c)
                out = p.getCameraImage(96, 96, view, proj, renderer=p.ER_TINY_RENDERER, shadow=0,
                                       lightDirection=[0.3, 0.5, 1.0], lightAmbientCoeff=shading.TINY_AMBIENT,
                                       lightDiffuseCoeff=shading.TINY_DIFFUSE, lightSpecularCoeff=0.0,
                                       physicsClientId=c)
                shots.append(np.asarray(out[2], dtype=np.uint8).reshape(96, 96, 4))
            p.removeBody(body, physicsClientId=c)
            images.append(np.stack(shots))
        drawn = (images[0][..., :3] < 250).any(axis=-1).mean()
        assert drawn > 0.05, "the box is not in view"
        assert np.array_equal(images[0], images[1])
    finally:
        p.disconnect(c)


def test_a_box_file_with_a_light_carries_the_matching_normals():
    light = (0.3, -0.5, 1.2)
    text = open(meshfiles.box_obj((0.5, 0.4, 0.3), None, light)).read()
    normals = [tuple(float(v) for v in ln.split()[1:]) for ln in text.splitlines() if ln.startswith("vn ")]
    own = [tuple(float(v) for v in ln.split()[1:]) for ln in open(meshfiles.box_obj((0.5, 0.4, 0.3), None)).read()
           .splitlines() if ln.startswith("vn ")]
    assert len(normals) == len(own) == 24
    for n, m in zip(normals, own):
        assert shading.egl_shade(n, light) == pytest.approx(shading.tiny_shade(m, light), abs=1e-5)


def _egl_or_skip() -> None:
    if rendering.egl_device() is None:
        pytest.skip("pybullet's EGL plugin does not load here (no EGL library or device)")


def test_egls_shading_model_is_what_semx_assumes():
    """A white quad under EGL, its normal all round the light: the brightness is
    :func:`shading.egl_shade` (so a pybullet whose shader changed fails here, not in training)."""
    _egl_or_skip()
    p = rendering.import_pybullet()
    client, _, _ = rendering.open_client("egl", 64, 64)
    try:
        view = p.computeViewMatrix([0, 0, 3], [0, 0, 0], [0, 1, 0], physicsClientId=client)
        proj = p.computeProjectionMatrixFOV(60, 1, 0.1, 10, physicsClientId=client)
        light = (0.4, 0.3, 1.0)
        for deg in range(0, 360, 30):
            a = math.radians(deg)
            n = (math.sin(a), 0.0, math.cos(a))
            text = "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n" \
                   f"vn {n[0]:.6f} {n[1]:.6f} {n[2]:.6f}\nusemtl semx\nf 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n"
            vis = p.createVisualShape(p.GEOM_MESH, fileName=meshfiles.with_material(text, None), rgbaColor=[1, 1, 1, 1],
                                      physicsClientId=client)
            body = p.createMultiBody(0, -1, vis, physicsClientId=client)
            out = p.getCameraImage(64, 64, view, proj, renderer=p.ER_BULLET_HARDWARE_OPENGL, shadow=0,
                                   lightDirection=list(light), physicsClientId=client)
            p.removeBody(body, physicsClientId=client)
            seen = float(np.asarray(out[2], dtype=np.uint8).reshape(64, 64, 4)[24:40, 24:40, 0].mean()) / 255
            assert seen == pytest.approx(shading.egl_shade(n, light), abs=0.01), f"normal at {deg}°"
    finally:
        rendering.disconnect(client)


def test_domain_randomisation_keeps_egl_frames_like_tinyrenderers():
    """Domain randomisation moves the light, retextures, tints, shifts furniture and turns small
    objects after the build: EGL's shell and boxes follow (rebuilt with the new shading), and its
    frames stay as bright as TinyRenderer's, with the same segmentation."""
    _egl_or_skip()
    from semx.scenes.rooms import RoomsParams, RoomsScene

    camera = CameraIntrinsics(width=160, height=120, fov_deg=90.0, height_m=1.5)
    dr = {"lights": True, "textures": True, "furniture_jitter_m": 0.1, "small_objects": True}
    frames, lights = {}, set()
    for renderer in ("tiny", "egl"):
        scene = RoomsScene(RoomsParams(), PluginContext(camera=camera, extras={"domain_randomization": dr,
                                                                                "renderer": renderer}))
        try:
            frames[renderer] = []
            for room in ("living_room-12", "kitchen-06"):
                scene.load(room)
                for seed in range(3):
                    frames[renderer].append(scene.reset(seed))
                    lights.add(scene.world.light_direction)
        finally:
            scene.close()
    assert len(lights) > 2, "the light did not move"
    for a, b in zip(frames["tiny"], frames["egl"]):
        mad = float(np.abs(a.rgb.astype(int) - b.rgb.astype(int)).mean())
        assert mad < 4.0, f"{a.scene_id}: EGL and TinyRenderer differ by {mad:.1f} grey levels"
        assert float((a.seg == b.seg).mean()) >= 0.99, f"{a.scene_id}: segmentation differs"
