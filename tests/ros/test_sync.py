"""Left/right pairing by stamp inside the perception node (no rclpy needed)."""

import numpy as np

from bridge.ros.sync import StereoSync

IMG = np.zeros((2, 2), np.uint8)


def test_pairs_survive_left_images_delivered_ahead_of_their_right_ones():
    # A busy node: both queues filled during a long detection, the executor drains the left
    # queue first (three lefts, 1 s apart), then the rights.
    sync = StereoSync()
    out = []
    for t in (0.0, 1.0, 2.0):
        out += sync.add_left(t, IMG)
    for t in (0.0, 1.0, 2.0):
        out += sync.add_right(t, IMG + 1)
    print(f"frames {[(f.stamp_s, f.right is not None) for f in out]}, alone {sync.left_alone}")
    assert [(f.stamp_s, f.right is not None) for f in out] == [
        (0.0, True),
        (1.0, True),
        (2.0, True),
    ]
    assert sync.left_alone == 0 and sync.right_dropped == 0


def test_a_lost_right_image_releases_its_left_as_soon_as_a_later_right_comes():
    sync = StereoSync()
    assert sync.add_left(0.0, IMG) == []
    assert sync.add_left(0.1, IMG) == []  # right 0.0 was lost
    out = sync.add_right(0.1, IMG)
    assert [(f.stamp_s, f.right is None) for f in out] == [(0.0, True), (0.1, False)]
    # A right image whose left was lost is dropped once a later left has come.
    assert sync.add_right(0.2, IMG) == []
    assert sync.add_left(0.3, IMG) == [] and sync.right_dropped == 1
    # The right stream stops: lefts are released alone once their side is max_wait_s past.
    frames = []
    for k in range(4, 30):
        frames += sync.add_left(0.1 * k, IMG)
    print(f"mono frames released after the right stream stopped: {len(frames)}")
    assert frames and all(f.right is None for f in frames)
    assert frames[0].stamp_s == 0.3 and len(sync._left) <= 21
