# Object scans (turntable or range scans of a single object), coordinates in metres.
units: m
voxel_size: 0.005       # m
features: hybrid        # the object model at this voxel (below), FPFH only when its pose is not valid
weights: igasa_object.safetensors  # the room-scale model fine-tuned on synthetic object scans (weights/README.md)
validation:
  min_inliers: 10
  min_inlier_ratio: 0.02
  verify_symmetry: true   # small objects are often symmetric: a turned pose that fits as well makes the result ambiguous
# The learned path (learned | hybrid) runs the 0.05 m model at this voxel: clouds are scaled by
# (model voxel / voxel_size) before the network and its matches scaled back.
allow_geometry_override: true
