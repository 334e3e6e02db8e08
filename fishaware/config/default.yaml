# fishaware default configuration.
#
# One top-level section per component; each maps onto that component's frozen settings
# dataclass (units are in the key names: _m metres, _s seconds, _deg degrees, _px pixels,
# _m_s metres per second). Unknown keys, wrong types and out-of-range values are rejected
# with the file, key path, expectation and the value found. Omitted keys take the defaults
# shown here. Copy this file and edit it; pass it with --config where a command takes one.

# Stereo camera (the paper's rig: 2 x 1920x1200, 42 mm baseline, 25 fps) and its mount.
rig:
  image_width_px: 1920
  image_height_px: 1200
  hfov_deg: 72.0            # horizontal field of view in water
  baseline_m: 0.042
  fps: 25.0
  mount_position_m: [0.22, 0.0, -0.05]   # left camera centre in body FRD
  mount_rpy_deg: [0.0, 0.0, 0.0]         # 0,0,0 looks straight ahead

# Vehicle size and look (BlueROV2 heavy).
vehicle_body:
  length_m: 0.457
  width_m: 0.575
  height_m: 0.254
  hull_radius_m: 0.37       # bounding circle used for clearance and standoff
  colour: black

# The mission the runtime flies when none is given (a net-wall transect).
mission:
  kind: net_transect        # waypoints | net_transect | lawnmower | station_keeping | hold
  speed_m_s: 0.3
  pen_centre_m: [0.0, 0.0]
  pen_radius_m: 25.0
  distance_from_net_m: 2.0
  depth_m: 8.0
  start_deg: 0.0
  end_deg: 60.0
