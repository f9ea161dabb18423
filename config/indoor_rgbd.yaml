# Indoor RGB-D fragments and frames (3DMatch-like), coordinates in metres.
# Distances named *_factor are multiples of voxel_size; `igasa_register --dump-config` lists every key.
units: m
voxel_size: 0.05        # m; 2.5-5 cm suits room-scale RGB-D scans
features: hybrid        # fpfh | learned | hybrid (hybrid: learned first, FPFH only when that pose is not valid)
weights: igasa_indoor.safetensors  # a bare name is looked up in the shipped weights folder
fpfh:
  normal_radius_factor: 2.0
  feature_radius_factor: 5.0
  matching: union
consistency:
  sigma_factor: 3.0
  inlier_factor: 2.0
  num_seeds: 128
  seed_k: 64
  top_k: 1000
igar:
  iterations: 5
  sigma_factor: 1.0     # sigma = 0.05 m
  tau_factor: 2.0       # tau = 0.10 m
icp:
  enabled: true
validation:
  min_inliers: 10
  min_inlier_ratio: 0.02
  min_uniqueness: 1.5
learned:
  overlap_threshold: 0.3  # with a file that has the overlap head: skip superpoint pairs it puts outside the overlap (README, "Correspondence sources")
  ensemble_pass: 4      # a last pass on 4 re-posed copies when no pass gives a valid pose (README, "Correspondence sources")
  coarse_pass_factor: 2  # one more pass at 2x the network's voxel when a cropped pass gives no valid pose (README, "Large and odd input")
