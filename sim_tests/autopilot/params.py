"""The simulated autopilot's parameter table, under ArduSub's names for the chosen release."""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim_tests.autopilot.config import SimAutopilotConfig

# MAV_PARAM_TYPE values used by ArduPilot.
INT8 = 2
INT16 = 4
INT32 = 6
REAL32 = 9

_INT_RANGE = {INT8: (-128, 127), INT16: (-32768, 32767), INT32: (-(2**31), 2**31 - 1)}


@dataclass(slots=True)
class _Param:
    value: float
    kind: int


def release_names(release: str) -> dict[str, str]:
    """The parameter names that differ between ArduSub releases (ARDUSUB.md)."""
    if release == "4.5":
        return {"sysid": "SYSID_THISMAV", "gcs_sysid": "SYSID_MYGCS", "enforce": "SYSID_ENFORCE"}
    return {"sysid": "MAV_SYSID", "gcs_sysid": "MAV_GCS_SYSID", "enforce": "MAV_OPTIONS"}


class ParamStore:
    """Name -> value table answering the MAVLink parameter protocol.

    Values are kept as floats, as they travel in PARAM_VALUE; integer types are rounded and
    clipped to their range on set, as ArduPilot's ``AP_Param`` does.
    """

    def __init__(self, cfg: SimAutopilotConfig) -> None:
        self.names = release_names(cfg.release)
        table: list[tuple[str, float, int]] = [
            (self.names["sysid"], cfg.sysid, INT16),
            (self.names["gcs_sysid"], cfg.gcs_sysid, INT16),
            (self.names["enforce"], 1.0 if cfg.enforce_gcs_sysid else 0.0, INT8),
            ("FS_GCS_ENABLE", cfg.fs_gcs_enable, INT8),
            ("FS_GCS_TIMEOUT", cfg.fs_gcs_timeout_s, REAL32),
            ("FS_PILOT_INPUT", cfg.fs_pilot_input, INT8),
            ("FS_PILOT_TIMEOUT", cfg.fs_pilot_timeout_s, REAL32),
            ("FS_LEAK_ENABLE", cfg.fs_leak_enable, INT8),
            ("FS_EKF_ACTION", cfg.fs_ekf_action, INT8),
            ("BATT_FS_LOW_ACT", cfg.batt_fs_low_act, INT8),
            ("RC_OVERRIDE_TIME", cfg.rc_override_time_s, REAL32),
            ("PILOT_SPEED_UP", cfg.pilot_speed_up_cm_s, INT16),
            ("PILOT_SPEED_DN", cfg.pilot_speed_dn_cm_s, INT16),
            ("THR_DZ", 100, INT16),
            ("WPNAV_SPEED", cfg.wpnav_speed_cm_s, REAL32),
        ]
        self._params: dict[str, _Param] = {n: _Param(float(v), k) for n, v, k in table}
        self._order = [n for n, _, _ in table]

    def __len__(self) -> int:
        return len(self._order)

    def __contains__(self, name: str) -> bool:
        return name in self._params

    def get(self, name: str) -> float:
        """The value of a parameter (KeyError for a name this table lacks)."""
        return self._params[name].value

    def kind(self, name: str) -> int:
        """MAV_PARAM_TYPE of a parameter."""
        return self._params[name].kind

    def index(self, name: str) -> int:
        """Position of a parameter in PARAM_REQUEST_LIST order."""
        return self._order.index(name)

    def name_at(self, index: int) -> str | None:
        """The parameter at ``index``, or None when out of range."""
        return self._order[index] if 0 <= index < len(self._order) else None

    def set(self, name: str, value: float) -> bool:
        """Set a parameter; returns False (and changes nothing) for unknown names or NaN/inf."""
        p = self._params.get(name)
        if p is None or not math.isfinite(value):
            return False
        if p.kind in _INT_RANGE:
            lo, hi = _INT_RANGE[p.kind]
            value = float(min(hi, max(lo, round(value))))
        p.value = float(value)
        return True

    @property
    def gcs_sysid(self) -> int:
        """The GCS system id the vehicle takes control from."""
        return int(self.get(self.names["gcs_sysid"]))

    @property
    def enforce_gcs_sysid(self) -> bool:
        """Whether traffic from any other system id is ignored (MAV_OPTIONS bit 0)."""
        return bool(int(self.get(self.names["enforce"])) & 1)
