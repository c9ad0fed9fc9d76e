"""Adaptive trajectory identification under the panorama (paper, Sec. 3.2),
with the two Cartesian baselines of its ablation (Table 4)."""
