"""The perception node picks its depth route as the runtime does (``perception.route``)."""

import pytest

from tests.ros.graph_helpers import HEIGHT_PX, WIDTH_PX, BlobDetector, small_config, start_launch

pytestmark = pytest.mark.ros


@pytest.fixture
def ros_context():
    import rclpy

    rclpy.init()
    yield
    rclpy.shutdown()


def _calib():
    from fishaware.rig import StereoRigConfig
    from perception.calibration import StereoCalibration

    return StereoCalibration.from_rig(
        StereoRigConfig(image_width_px=WIDTH_PX, image_height_px=HEIGHT_PX)
    )


@pytest.mark.parametrize(
    ("route", "depth_class", "pipeline"),
    [("segment_depth", "StereoDepth", "segment_depth"), ("bbox_depth", "StereoDepth", "bbox_depth"),
     ("feature", "FeatureDepth", None)],
)  # fmt: skip
def test_perception_node_builds_the_configured_route(ros_context, route, depth_class, pipeline):
    from bridge.ros.perception_node import PerceptionNode
    from perception.runner import PerceptionConfig

    node = PerceptionNode(BlobDetector(), _calib(), PerceptionConfig(route=route))
    try:
        depth = node.perception.depth
        assert type(depth).__name__ == depth_class
        if pipeline is not None:
            assert depth.cfg.pipeline == pipeline
        assert node.get_parameter("perception.route").value == route
    finally:
        node.destroy_node()


def test_perception_node_refuses_a_route_without_its_model(ros_context):
    from bridge.ros.perception_node import PerceptionNode
    from fishaware.config import ConfigError
    from perception.runner import PerceptionConfig

    with pytest.raises(ConfigError, match=r"cfg\.yaml: perception_routes\.mono\.model_path"):
        PerceptionNode(
            BlobDetector(), _calib(), PerceptionConfig(route="monocular"), config_source="cfg.yaml"
        )


def test_launch_exits_2_naming_the_missing_route_model(tmp_path):
    cfg = small_config(tmp_path / "cfg.yaml", perception={"route": "monocular"})
    proc = start_launch(
        "--config", str(cfg), "--no-vehicle", "--duration", "5",
        "--detector", "tests.ros.graph_helpers:BlobDetector",
    )  # fmt: skip
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2, out
    assert f"{cfg}: perception_routes.mono.model_path: expected a monocular depth ONNX" in out
