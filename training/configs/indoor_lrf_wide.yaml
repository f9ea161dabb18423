# A wider attention stage for the capacity question (LOG 12-21 session 14): the paper-scale hidden and coarse
# widths (256) on the shipped LRF backbone and voxel; otherwise "indoor_lrf".
base: indoor_lrf
hidden_dim: 256
coarse_dim: 256
