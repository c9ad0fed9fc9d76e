"""Differentiable Gaussian rasterization (issue 5): the projection with gsplat
1.5.3's math (``project``) and a dense reference renderer (``reference``)."""
