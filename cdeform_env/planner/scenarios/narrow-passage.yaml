# Narrow passage (issue 14): a 2 x 4 team, 0.8 m apart, flies along +x through a 2.0 m gap
# between two walls, narrower than its 2.4 m span (2.85 m with the 2(delta + r) margin). It
# compresses laterally to eps_y = 0.6 (spacing 0.48 m >= 2(delta + r) = 0.45 m) on the way to
# the walls, crosses the gap compressed and expands back on the far side. Certified by
# `cdeform plan narrow-passage`: strains >= eps_min = 0.5625 and every reference >= delta + r
# from both walls.
name: narrow-passage
initial_positions:
  - [1.0, 1.3, 1.0]   # cf1
  - [1.0, 2.1, 1.0]   # cf2
  - [1.0, 2.9, 1.0]   # cf3
  - [1.0, 3.7, 1.0]   # cf4
  - [1.8, 1.3, 1.0]   # cf5
  - [1.8, 2.1, 1.0]   # cf6
  - [1.8, 2.9, 1.0]   # cf7
  - [1.8, 3.7, 1.0]   # cf8
center: centroid
keyframes:
  - {principal_strains: [1.0, 0.6, 1.0], angles: [0, 0, 0], translation: [1.6, 0, 0], duration: 10.0, hold: 1.0}
  - {principal_strains: [1.0, 0.6, 1.0], angles: [0, 0, 0], translation: [3.6, 0, 0], duration: 8.0, hold: 1.0}
  - {principal_strains: [1.0, 1.0, 1.0], angles: [0, 0, 0], translation: [4.4, 0, 0], duration: 8.0}
hold: 4.0
delta: 0.125
radius: 0.1
obstacles:
  - {name: wall-south, box: {center: [4.0, 0.75, 1.25], size: [0.2, 1.5, 2.5]}}
  - {name: wall-north, box: {center: [4.0, 4.25, 1.25], size: [0.2, 1.5, 2.5]}}
arena: {low: [0.0, 0.0, 0.0], high: [7.5, 5.0, 2.5]}
