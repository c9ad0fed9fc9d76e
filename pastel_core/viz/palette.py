"""The colours of pastel's figures, in one place (RGB uint8 tuples).

Trajectory ``m`` is drawn in ``TRAJECTORY_RGB[m % len(TRAJECTORY_RGB)]`` in
every figure, so a trajectory keeps its colour from the panorama to the top
view. The palette avoids grey (input cameras, footprints) and magenta (pixels
new from novel views); lines get a dark outline so each colour reads on the
dark panorama, on the colour-mapped frame counts and on the white top view.
"""

RGB = tuple[int, int, int]

#: Distinct trajectory colours (tab10 order, brightened, without grey and pink).
TRAJECTORY_RGB: tuple[RGB, ...] = (
    (255, 127, 14),  # orange
    (40, 140, 240),  # blue
    (50, 200, 60),  # green
    (230, 40, 40),  # red
    (160, 110, 230),  # purple
    (30, 210, 225),  # cyan
    (210, 210, 40),  # olive
    (170, 100, 70),  # brown
)

#: Panorama pixels nothing observed.
UNOBSERVED_RGB: RGB = (38, 38, 42)
#: Tint of panorama pixels first seen by the novel views.
NOVEL_RGB: RGB = (255, 0, 255)
#: Input frame footprints on the panorama and grid lines.
FOOTPRINT_RGB: RGB = (235, 235, 235)
GRID_RGB: RGB = (150, 150, 150)
#: Top view: background, input cameras, extra scene points, the spherical centre.
PAPER_RGB: RGB = (255, 255, 255)
CAMERA_RGB: RGB = (120, 120, 120)
SCENE_POINT_RGB: RGB = (150, 150, 150)
CENTRE_RGB: RGB = (0, 0, 0)
#: Text and outlines.
DARK_RGB: RGB = (0, 0, 0)
LIGHT_RGB: RGB = (255, 255, 255)


def trajectory_rgb(index: int) -> RGB:
    """Colour of trajectory ``index`` (the palette cycles)."""
    return TRAJECTORY_RGB[index % len(TRAJECTORY_RGB)]
