"""Panoramic scene alignment (paper, Sec. 3.1): every frame's points projected
into one equirectangular panorama about the spherical centre P^c."""
