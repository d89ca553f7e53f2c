# Tracking demo (paper section V, Fig. 4): a cuboid building in front of the parked machine; the
# operator follows its edges in closed-loop Cartesian mode with a laser pointer on the basket.
# Frame O0 (slew axis at boom-pivot height, x forward, z up), metres; ground is at -base_height_m.
name: cuboid building
box: {x_min: 16.0, x_max: 26.0, y_min: -7.0, y_max: 7.0, height_m: 16.0}   # height above ground
# The edge path drawn on the face x = x_min, followed from the first point to the last (O0 frame):
# up the left corner, along the roof edge, down the right corner.
edge_path:
  - [16.0, 6.0, 1.0]
  - [16.0, 6.0, 13.5]
  - [16.0, -6.0, 13.5]
  - [16.0, -6.0, 1.0]
arrive_tolerance_m: 0.3      # laser within this of the start/end point starts/stops the clock
residual_window_s: 3.0       # residual vibration measured over this long after the end point
