import numpy as np

from fishaware.frames import Frame
from fishaware.types import Detections
from perception.bytetrack import ByteTrackConfig, ByteTracker


def _d(t: float, boxes, scores) -> Detections:
    b = np.asarray(boxes, float).reshape(-1, 4)
    n = len(b)
    return Detections(
        t,
        Frame.CAM_LEFT_OPTICAL,
        b,
        np.asarray(scores, float),
        np.zeros(n, np.int64),
        -np.ones(n, np.int64),
    )


def _box(x: float, y: float = 100.0, w: float = 40.0, h: float = 60.0):
    return [x, y, x + w, y + h]


def test_low_score_box_keeps_a_track_alive_but_never_starts_one():
    tr = ByteTracker()
    ids = []
    scores = [0.9, 0.9, 0.3, 0.25, 0.9]  # partial occlusion drops the score for two frames
    for k, s in enumerate(scores):
        out = tr.step(_d(0.04 * k, [_box(100 + 5 * k)], [s]))
        ids.append(int(out.track_id[0]))
    print("ids through occlusion", ids)
    assert ids == [1, 1, 1, 1, 1]
    tr2 = ByteTracker()
    for k in range(4):
        out = tr2.step(_d(0.04 * k, [_box(300)], [0.4]))
        assert out.track_id[0] == -1
    assert tr2.active_track_ids == []


def test_new_tracks_need_new_track_thresh_and_a_second_frame():
    tr = ByteTracker()
    tr.step(_d(0.0, [_box(100)], [0.9]))  # first frame activates at once (reference)
    out = tr.step(_d(0.04, [_box(102), _box(400), _box(700)], [0.9, 0.7, 0.55]))
    assert out.track_id.tolist() == [1, -1, -1]  # 0.7 starts an unconfirmed track, 0.55 none
    out = tr.step(_d(0.08, [_box(104), _box(401), _box(700)], [0.9, 0.7, 0.55]))
    assert out.track_id.tolist() == [1, 2, -1]


def test_lost_buffer_is_in_seconds_not_frames():
    for fps in (10.0, 25.0, 50.0):
        dt = 1.0 / fps
        results = {}
        for gap_s in (0.8, 1.6):
            tr = ByteTracker(ByteTrackConfig(lost_track_buffer_s=1.2))
            t = 0.0
            for _ in range(5):
                tr.step(_d(t, [_box(100)], [0.9]))
                t += dt
            n_gap = round(gap_s * fps)
            for _ in range(n_gap):
                tr.step(_d(t, [], []))
                t += dt
            out = tr.step(_d(t, [_box(100)], [0.9]))
            out = tr.step(_d(t + dt, [_box(100)], [0.9]))
            results[gap_s] = int(out.track_id[0])
        print(f"{fps} fps: id after 0.8 s gap {results[0.8]}, after 1.6 s gap {results[1.6]}")
        assert results[0.8] == 1  # recovered inside the buffer
        assert results[1.6] == 2  # buffer expired: a new id


def test_two_fins_crossing_keep_their_ids():
    tr = ByteTracker()
    seen = {1: [], 2: []}
    for k in range(30):
        t = 0.04 * k
        a = _box(100 + 12 * k, 100)
        b = _box(460 - 12 * k, 130)
        out = tr.step(_d(t, [a, b], [0.9, 0.85]))
        for x, i in zip((a[0], b[0]), out.track_id, strict=True):
            if i > 0:
                seen[int(i)].append(x)
    # Track 1 moved right the whole time, track 2 left: ids never swapped at the crossing.
    assert np.all(np.diff(seen[1]) > 0) and np.all(np.diff(seen[2]) < 0)
    assert len(seen[1]) == 30 and len(seen[2]) == 30
