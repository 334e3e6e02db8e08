"""The MCAP recording keeps its own clock and records the wall-clock moment beside it (issue 19)."""

from mcap.reader import make_reader

from bridge.recording import McapRecorder, TimeBase, read_time_base
from bridge.ros import convert

WALL_NS = 1_765_900_800_123_456_789  # 2025-12-16 16:00:00.123456789 UTC


def test_first_message_writes_the_wall_clock_base_and_stamps_stay_on_the_run_clock(tmp_path):
    path = tmp_path / "run.mcap"
    reads: list[int] = []

    def wall() -> int:
        reads.append(WALL_NS)
        return WALL_NS

    with McapRecorder(path, {"scenario": "unit"}, wall_clock_ns=wall) as rec:
        for k in range(3):
            t = 0.5 + 0.1 * k  # sim time
            rec.write("/fishaware/status", convert.diagnostic_array(t, [("x", 0, "ok", {})]), t)
    assert reads == [WALL_NS]  # read once, at the first message
    base = read_time_base(path)
    print(base, base.as_metadata() if base else None)
    assert base == TimeBase(first_log_time_s=0.5, wall_clock_unix_ns=WALL_NS)
    assert base.wall_clock_utc == "2025-12-16T16:00:00.123457+00:00"
    with path.open("rb") as fh:
        reader = make_reader(fh)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        log_ns = [m.log_time for _, _, m in reader.iter_messages()]
    assert meta["fishaware"] == {"scenario": "unit"}
    assert meta["time_base"]["wall_clock_unix_ns"] == str(WALL_NS)
    assert meta["time_base"]["wall_clock_utc"] == "2025-12-16T16:00:00.123457+00:00"
    assert log_ns == [500_000_000, 600_000_000, 700_000_000]  # not shifted onto the wall clock


def test_a_recording_without_messages_has_no_time_base(tmp_path):
    path = tmp_path / "empty.mcap"
    McapRecorder(path).close()
    assert read_time_base(path) is None
