# Slanted slot (issue 14): the narrow-passage team meets a wall whose only opening is a 0.6 m
# slot tilted 30 deg about the direction of flight (x). Flat, the 2.4 m-wide team cannot pass
# (its outer drones would sit 0.6 m off the slot's axis); it rolls rigidly by 30 deg about its
# centroid while climbing 0.5 m to the slot, crosses it, and rolls back level on the far side.
# The two slabs around the slot are boxes rolled by the same 30 deg (obstacle `angles`).
name: slanted-slot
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
  - {principal_strains: [1, 1, 1], rotation: [0.5235987756, 0, 0], translation: [1.6, 0, 0.5], duration: 10.0, hold: 1.0}
  - {principal_strains: [1, 1, 1], rotation: [0.5235987756, 0, 0], translation: [3.6, 0, 0.5], duration: 8.0, hold: 1.0}
  - {principal_strains: [1, 1, 1], rotation: [0, 0, 0], translation: [4.4, 0, 0], duration: 8.0}
hold: 4.0
delta: 0.125
radius: 0.1
obstacles:
  # slot axis through (4.0, 2.5, 1.5) along (0, cos 30, sin 30); normal n = (0, -sin 30, cos 30);
  # each slab is 2 m thick along n with its face 0.3 m from the axis: centre = axis +/- 1.3 n
  - {name: slab-upper, box: {center: [4.0, 1.85, 2.625833], size: [0.2, 7.0, 2.0], angles: [0.5235987756, 0, 0]}}
  - {name: slab-lower, box: {center: [4.0, 3.15, 0.374167], size: [0.2, 7.0, 2.0], angles: [0.5235987756, 0, 0]}}
arena: {low: [0.0, 0.0, 0.0], high: [7.5, 5.0, 3.0]}
