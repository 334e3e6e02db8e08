%YAML 1.2
---
image_width: 1920
image_height: 1200
M1: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1321.3266436523265, 0., 959.5, 0., 1321.3266436523265, 599.5,
       0., 0., 1. ]
D1: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
M2: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1321.3266436523265, 0., 959.5, 0., 1321.3266436523265, 599.5,
       0., 0., 1. ]
D2: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
