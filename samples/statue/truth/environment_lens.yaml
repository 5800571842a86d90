%YAML 1.2
---
model: fisheye
image_width: 256
image_height: 256
K: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 77.551709506252635, 0., 128.80000000000001, 0.,
       77.70681292526514, 126.7, 0., 0., 1. ]
D: !!opencv-matrix
   rows: 1
   cols: 4
   dt: d
   data: [ -0.02, 0.0040000000000000001, -0.00080000000000000004, 0.0001 ]
R: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1., 0., 0., 0., 0., -1., 0., 1., 0. ]
