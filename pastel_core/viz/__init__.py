"""Figures for researchers: the panorama and trajectory stages drawn as RGB uint8 images (paper, Fig. 2)."""
