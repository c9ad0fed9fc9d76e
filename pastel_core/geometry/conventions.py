"""The one place where pastel's geometric conventions are stated.

Everything in pastel, from loaders to the rasterizer, follows these; foreign
conventions are converted at the IO boundary by one named function each
(``pastel_core/geometry/convert.py``). ``docs/conventions.md`` has the figure.

Camera
    OpenCV axes: +x right, +y down, +z forward (the optical axis).
    A camera pose is stored as ``cam_from_world``: a 4x4 float64 matrix with
    ``x_in_cam = cam_from_world @ x_in_world`` (homogeneous). Its inverse is
    ``world_from_cam``; the camera centre is ``world_from_cam[:3, 3]``.

Intrinsics
    Pinhole ``K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` in pixels, with pixel
    (0, 0) the *centre* of the top-left pixel (COLMAP/pycolmap put the corner
    there and convert with ``-= 0.5``; DyCheck's ``use_center=True`` shoots
    rays at ``(j + 0.5, i + 0.5)`` in a corner-at-origin frame, which is the
    same ray set as pastel's ``(j, i)``). Downscaling an image by ``factor``
    maps a pixel centre ``p`` to ``(p + 0.5) / factor - 0.5``.

Quaternions
    ``(w, x, y, z)``, unit norm, ``w >= 0`` after canonicalisation. gsplat's
    ``rasterization`` takes this order too; pycolmap prints ``xyzw``.

Depth
    ``depth_m``: z-depth along camera +z (not ray length), metres in the
    dataset's world units; 0 marks an invalid pixel.

Images
    RGB uint8 ``[H, W, 3]`` as stored and loaded (sRGB values as captured, no
    linearisation): a split's frames are one npy uint8 ``[N, H, W, 3]`` in the
    artifact store, read through a memory map; dataset image and video files
    decode to uint8, and the panorama's colour is a uint8 PNG. A frame becomes
    float32 in ``[0, 1]`` (``/ 255``) where a computation needs it: the fit's
    targets, the prior's inputs (the warp marks invalid pixels -1), the depth
    estimators. Renders are float32 in ``[0, 1]``, quantised to uint8 for
    evaluation; metrics score float64 on the uint8 grid. Masks are ``[H, W]``
    bool (npy bool in the store), PNG 0/255 in datasets. Frames are indexed by
    integer ``t``; times ``time_s``.

World and panorama
    The world frame is the dataset's own (DyCheck: the Record3D frame, metres;
    its ``scene.json`` normalisation is recorded as a Sim(3), not applied).
    ``world_up`` is a unit vector in world coordinates (DyCheck ``extra.json``
    "up"; the synthetic scenes are y-up like DyCheck). The panorama frame has
    its +z axis along ``world_up``; longitude ``theta = atan2(y, x)`` in
    ``[-pi, pi)`` about +z with theta = 0 on the panorama +x axis, latitude
    ``phi = atan2(z, hypot(x, y))`` in ``[-pi/2, pi/2]``, positive up.
    Equirectangular images are ``[H, W]`` with
    ``u = (theta / 2pi + 0.5) W`` and ``v = (0.5 - phi / pi) H`` (paper, Sec.
    3.1), in continuous coordinates: pixel ``(i, j)`` covers
    ``[j, j + 1) x [i, i + 1)``, its centre at ``(j + 0.5, i + 0.5)``. The
    default is the paper's 2048 x 2048 (``PanoramaConfig.width_px`` /
    ``height_px``), so a pixel spans twice the angle horizontally that it spans
    vertically; ``[H, 2H]`` gives square pixels.
"""

import math

#: OpenCV camera axes in camera coordinates.
CAMERA_RIGHT = (1.0, 0.0, 0.0)
CAMERA_DOWN = (0.0, 1.0, 0.0)
CAMERA_FORWARD = (0.0, 0.0, 1.0)

#: OpenGL/Blender/NeRF camera axes (+x right, +y up, looking along -z) differ
#: from OpenCV by this diagonal applied on the camera side.
OPENGL_FROM_OPENCV_DIAG = (1.0, -1.0, -1.0)

#: Quaternion component order used everywhere in pastel.
QUATERNION_ORDER = "wxyz"

#: Pixel coordinate of the centre of the top-left pixel.
PIXEL_CENTER_OFFSET = 0.0

#: Depth maps are z-depth (distance along the optical axis), never ray length.
DEPTH_KIND = "z"

#: Value stored for invalid depth.
INVALID_DEPTH = 0.0

#: Value the warper stores for pixels nothing projects to (paper, Sec. 3.3).
INVALID_PIXEL = -1.0

#: World up used by the synthetic scenes (y-up, as DyCheck's iPhone captures).
SYNTH_WORLD_UP = (0.0, 1.0, 0.0)

TWO_PI = 2.0 * math.pi
