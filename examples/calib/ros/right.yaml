image_width: 1920
image_height: 1200
camera_name: right
camera_matrix:
  rows: 3
  cols: 3
  data:
  - 1321.3266436523265
  - 0.0
  - 959.5
  - 0.0
  - 1321.3266436523265
  - 599.5
  - 0.0
  - 0.0
  - 1.0
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data:
  - 0.0
  - 0.0
  - 0.0
  - 0.0
  - 0.0
rectification_matrix:
  rows: 3
  cols: 3
  data:
  - 1.0
  - 0.0
  - 0.0
  - 0.0
  - 1.0
  - 0.0
  - 0.0
  - 0.0
  - 1.0
projection_matrix:
  rows: 3
  cols: 4
  data:
  - 1321.3266436523268
  - 0.0
  - 959.5
  - -55.495719033397734
  - 0.0
  - 1321.3266436523268
  - 599.5
  - 0.0
  - 0.0
  - 0.0
  - 1.0
  - 0.0
