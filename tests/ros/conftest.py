"""One ROS domain per xdist worker for the graph tests.

The root ``conftest.py`` picks a domain with ``setdefault`` when it is imported, but under
xdist the controller imports it first and its workers inherit the controller's environment, so
every worker kept the controller's domain: two graphs (say ``test_graph`` and
``test_sim_loop``) then saw each other's odometry, commands and observations. Here each worker
moves to its own domain, derived from the run's one (still 100..199), before any rclpy context
or graph process starts.
"""

import os

_worker = os.environ.get("PYTEST_XDIST_WORKER")
if _worker is not None:
    _base = int(os.environ.get("ROS_DOMAIN_ID", "100"))
    _index = int(_worker.lstrip("gw") or "0")
    # 37 is coprime with 100: workers 0..99 of one run get distinct domains.
    os.environ["ROS_DOMAIN_ID"] = str(100 + (_base - 100 + 37 * _index) % 100)
