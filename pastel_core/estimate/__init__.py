"""Stage 2, estimate: what a dataset does not ship (poses, intrinsics, depth, optical flow, dynamic masks),
each from a backend chosen in config (docs/inputs.md)."""
