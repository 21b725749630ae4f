%YAML:1.0
---
model_type: MEI
camera_name: image_02
image_width: 1400
image_height: 1400
mirror_parameters:
   xi: 2.2100000000000000e+00
distortion_parameters:
   k1: 1.6800000000000001e-02
   k2: 1.6500000000000000e+00
   p1: 4.2000000000000002e-04
   p2: 4.2500000000000003e-04
projection_parameters:
   gamma1: 1.3360000000000000e+03
   gamma2: 1.3355000000000000e+03
   u0: 7.1700000000000000e+02
   v0: 7.0550000000000000e+02
