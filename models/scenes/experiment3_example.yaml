# One disc among rectangles of any colour (the paper's experiment 3 layout). The blue
# rectangle's top is bent along its length (cylinder_axis: width), so at home the endoscope
# light draws a saturated streak across it: the paper's failure mode (one body, two boxes).
bodies:
- {name: disc, shape: disc, size: [0.005], color: orange, position: [-0.006, 0.003]}
- name: streaked
  shape: rectangle
  size: [0.007, 0.003]
  color: blue
  position: [0.004, 0.0015]
  yaw: 0.1
  top: cylinder
  cylinder_axis: width
- {name: domed, shape: rectangle, size: [0.007, 0.003], color: yellow, position: [-0.002, -0.004],
   yaw: -0.4}
- name: bent
  shape: rectangle
  size: [0.006, 0.003]
  color: orange
  position: [0.007, -0.005]
  yaw: 0.6
  top: cylinder
  cylinder_axis: length
lighting: {intensity: 4.0}
