# Outdoor spinning-LiDAR scans (KITTI-like), coordinates in metres.
units: m
voxel_size: 0.3         # m
features: hybrid        # fpfh | learned | hybrid (hybrid: learned first, FPFH only when that pose is not valid)
weights: igasa_outdoor.safetensors  # used by learned / hybrid; a bare name is looked up in the shipped weights folder
learned:
  coarse_pass_factor: 2  # one more pass at 2x the network's voxel when a cropped pass gives no valid pose: outdoor gate 67/67 instead of 65/67 (training/LOG.md session 24)
  first_pass_superpoints: 1000  # the network on 1000 superpoints first, on 1500 (limits) only when that pose is not valid: half the time on close scans (training/LOG.md session 23)
fpfh:
  normal_radius_factor: 2.0
  feature_radius_factor: 5.0
  matching: union
consistency:
  sigma_factor: 3.0
  inlier_factor: 2.0
igar:
  iterations: 5
  sigma_factor: 1.0     # sigma = 0.3 m
  tau_factor: 2.0       # tau = 0.6 m
validation:
  min_inliers: 10
  min_inlier_ratio: 0.02
  min_uniqueness: 1.5
  half_turn_below_ratio: 0.05  # as indoors; on the outdoor gate (134 runs) it changed no pose or flag and cost 2 % (learned) to 9 % (FPFH) time
