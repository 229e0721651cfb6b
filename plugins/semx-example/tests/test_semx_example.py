from semx.protocols import Action, Pose
from semx.testing import check_reward_layer, check_vlm_backend, make_frame, make_step, plugin_context

from semx_example.layers import VisitedCellsLayer
from semx_example.vlm import ConstantBackend


def test_visited_cells_honours_the_contract():
    layer = VisitedCellsLayer(VisitedCellsLayer.Params(), plugin_context())
    check_reward_layer(layer, [make_step(t=i) for i in range(4)])


def test_visited_cells_pays_once_per_cell():
    layer = VisitedCellsLayer(VisitedCellsLayer.Params(cell_m=1.0), plugin_context())
    poses = [Pose(0.1, 0.1, 0), Pose(0.6, 0.2, 0), Pose(1.2, 0.2, 0), Pose(0.3, 0.3, 0)]
    values = [layer.score(make_step(t, Action.MOVE_FORWARD, frame=make_frame(pose=p))).value for t, p in enumerate(poses)]
    assert values == [1.0, 0.0, 1.0, 0.0]


def test_constant_backend_honours_the_contract():
    backend = ConstantBackend(ConstantBackend.Params(score=0.5), plugin_context())
    result = check_vlm_backend(backend)
    assert result.ok and result.score == 0.5


def test_wall_follower_honours_the_baseline_contract():
    from semx.protocols import CameraIntrinsics, PluginContext
    from semx.scenes.testboxes import TestBoxesScene
    from semx.testing import check_baseline

    from semx_example.baselines import WallFollower

    camera = CameraIntrinsics(64, 48, 90.0)
    scene = TestBoxesScene(TestBoxesScene.Params(renderer="tiny"), PluginContext(camera=camera))
    try:
        actions = check_baseline(WallFollower(WallFollower.Params(), PluginContext(camera=camera)), scene, "boxes-01")
    finally:
        scene.close()
    assert Action.MOVE_FORWARD in actions and Action.ROTATE_LEFT in actions
