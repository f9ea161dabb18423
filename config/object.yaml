# Object scans (turntable or range scans of a single object), coordinates in metres.
units: m
voxel_size: 0.005       # m
features: hybrid        # the room-scale model at this voxel (below) and FPFH; the better pose is kept
weights: igasa_indoor.safetensors
validation:
  min_inliers: 10
  min_inlier_ratio: 0.02
# The learned path (learned | hybrid) runs the room-scale model at this voxel: clouds are scaled by
# (model voxel / voxel_size) before the network and its matches scaled back.
allow_geometry_override: true
