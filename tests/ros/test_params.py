"""Run-time parameters across processes: the standard parameter services of a running graph.

The graph (controller, annotated image) flies the bare simulated ArduSub (``--sim --scenario
none``: a vehicle holding 5 m deep, wall clock) in its own process. The test client plays the
perception: it publishes one fish 1.5 m ahead of the camera, then talks to the controller
through ``/controller/set_parameters`` and ``/controller/get_parameters`` like ``ros2 param
set`` does.
"""

import numpy as np
import pytest

from tests.ros.graph_helpers import small_config, start_launch, stop_launch, wait_for

pytestmark = pytest.mark.ros

FISH_RANGE_M = 1.5
BODY_LENGTH_M = 0.3


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    cfg = small_config(
        tmp_path_factory.mktemp("ros_params") / "cfg.yaml",
        mission={"kind": "hold", "duration_s": 600.0},
    )
    proc = start_launch("--sim", "--scenario", "none", "--config", str(cfg), "--duration", "120")
    yield proc
    code, _took_s, out = stop_launch(proc)
    print(out[-2000:])
    assert code == 0, out[-3000:]


class _Client:
    """Perception stand-in and a parameter client for the controller."""

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rcl_interfaces.srv import GetParameters, SetParameters
        from rclpy.node import Node
        from sensor_msgs.msg import PointCloud2
        from visualization_msgs.msg import MarkerArray

        from bridge.ros import common

        rclpy.init()
        self.node = Node("param_test_client")
        self.markers, self.planner_diag = [], []
        self.node.create_subscription(
            MarkerArray, common.FISH_MARKERS, self.markers.append, common.STATE_QOS
        )
        self.node.create_subscription(
            DiagnosticArray, common.DIAGNOSTICS, self._on_diag, common.STATE_QOS
        )
        self._obs = self.node.create_publisher(PointCloud2, common.OBSERVATIONS, common.STATE_QOS)
        self.set_client = self.node.create_client(SetParameters, "/controller/set_parameters")
        self.get_client = self.node.create_client(GetParameters, "/controller/get_parameters")
        self.node.create_timer(0.1, self._publish_fish)

    def _now_s(self):
        return self.node.get_clock().now().nanoseconds * 1e-9

    def _publish_fish(self):
        from sensor_msgs.msg import PointCloud2

        from bridge.ros import convert
        from bridge.ros.messages import fill_message
        from fishaware.frames import Frame
        from fishaware.types import FishObservations

        # Stamped 30 ms ago: an image's exposure precedes its observations, and the pose at
        # that stamp is then already in the tracker's history.
        obs = FishObservations(
            self._now_s() - 0.03, Frame.CAM_LEFT_OPTICAL, np.array([[0.0, 0.0, FISH_RANGE_M]]),
            np.diag([1e-4, 1e-4, 4e-4])[None], np.array([7]), np.array([BODY_LENGTH_M]),
            np.array([0.01]),
        )  # fmt: skip
        self._obs.publish(fill_message(PointCloud2(), convert.observation_cloud(obs)))

    def _on_diag(self, msg):
        for status in msg.status:
            if status.name == "fishaware/controller":
                self.planner_diag.append({kv.key: kv.value for kv in status.values})

    def call(self, client, request, timeout_s=10.0):
        assert wait_for(self.node, client.service_is_ready, timeout_s), "no parameter service"
        future = client.call_async(request)
        assert wait_for(self.node, future.done, timeout_s), "parameter service did not answer"
        return future.result()

    def set(self, **values):
        """SetParameters on the controller; returns [(successful, reason)] in order."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        req = SetParameters.Request()
        req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        return [(r.successful, r.reason) for r in self.call(self.set_client, req).results]

    def get(self, *names):
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        req = GetParameters.Request()
        req.names = list(names)
        values = self.call(self.get_client, req).values
        return [parameter_value_to_python(v) for v in values]

    def marker_k_bl(self):
        """k_BL the newest markers were drawn with: standoff diameter / (2 body lengths).

        The fish sphere's diameter is 0.2 body lengths, the standoff sphere's 2 k_BL.
        """
        for msg in reversed(self.markers):
            fish = [m.scale.x for m in msg.markers if m.ns == "fish"]
            standoff = [m.scale.x for m in msg.markers if m.ns == "standoff"]
            if fish and standoff:
                return standoff[0] / (2.0 * fish[0] / 0.2)
        return None

    def close(self):
        import rclpy

        self.node.destroy_node()
        rclpy.shutdown()


def test_k_bl_changes_through_the_parameter_service_and_bad_values_are_refused(graph):
    c = _Client()
    try:
        # The graph is up when the controller answers and reports plans and markers arrive.
        assert wait_for(c.node, lambda: len(c.markers) > 3 and len(c.planner_diag) > 1, 60), (
            "no markers / planner diagnostics from the graph"
        )
        assert c.get("standoff_body_lengths", "hard_min_body_lengths", "dt_s") == [3.8, 1.0, 0.25]
        k_markers_before = c.marker_k_bl()
        assert k_markers_before == pytest.approx(3.8, rel=1e-6)

        # Valid: k_BL 3.8 -> 6.0 is accepted, read back, and the planner plans with it; the
        # markers' standoff is drawn with it from the next tick.
        assert c.set(standoff_body_lengths=6.0) == [(True, "")]
        assert c.get("standoff_body_lengths") == [6.0]
        n = len(c.planner_diag)
        assert wait_for(c.node, lambda: len(c.planner_diag) > n + 1, 10)
        k_used = float(c.planner_diag[-1]["k_BL"])
        assert wait_for(c.node, lambda: abs(c.marker_k_bl() - 6.0) < 1e-6, 5)
        print(
            f"k_BL set 6.0: the planner now plans with k_BL {k_used}; markers' standoff "
            f"{k_markers_before:.3f} -> {c.marker_k_bl():.3f} body lengths"
        )
        assert k_used == 6.0

        # Invalid values are refused with a reason and change nothing.
        refusals = {
            "out of range": c.set(standoff_body_lengths=60.0),
            "hard minimum above standoff": c.set(hard_min_body_lengths=7.0),
            "read-only": c.set(dt_s=0.1),
            "wrong type": c.set(standoff_body_lengths="far"),
        }
        for what, [(ok, reason)] in refusals.items():
            print(f"refused ({what}): {reason}")
            assert not ok and reason, what
        assert "hard_min_body_lengths" in refusals["hard minimum above standoff"][0][1]
        assert "6.0" in refusals["hard minimum above standoff"][0][1]
        assert "range" in refusals["out of range"][0][1].lower()
        assert "read-only" in refusals["read-only"][0][1].lower()
        assert c.get("standoff_body_lengths", "hard_min_body_lengths", "dt_s") == [6.0, 1.0, 0.25]
        n = len(c.planner_diag)
        assert wait_for(c.node, lambda: len(c.planner_diag) > n + 1, 10)
        assert float(c.planner_diag[-1]["k_BL"]) == 6.0
        assert c.marker_k_bl() == pytest.approx(6.0, rel=1e-6)
        # The other sections are declared too, read-only.
        assert c.get("estimation.tracker.gate_probability", "runtime.rate_hz")[1] == 10.0
        [(ok, reason)] = c.set(**{"runtime.rate_hz": 20.0})
        assert not ok and "read-only" in reason.lower()
    finally:
        c.close()
