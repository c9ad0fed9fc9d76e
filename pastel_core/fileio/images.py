"""Image files: PNG through OpenCV, EXR through OpenImageIO.

In memory images are RGB(A) uint8 ``[H, W, C]`` or float32; OpenCV's BGR order
never leaves this module. OpenImageIO is imported lazily and always receives
3-D arrays (OIIO 3.2.2 mishandles 2-D ones).
"""

from pathlib import Path

import cv2
import numpy as np

from pastel_core.errors import ArtifactError
from pastel_core.fileio.atomic import atomic_write_bytes


def _to_bgr(image: np.ndarray) -> np.ndarray:
    if image.ndim == 2 or image.shape[-1] == 1:
        return image
    if image.shape[-1] == 3:
        return image[..., ::-1]
    if image.shape[-1] == 4:
        return image[..., [2, 1, 0, 3]]
    raise ArtifactError("<memory>", f"image with {image.shape[-1]} channels; expected 1, 3 or 4")


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of a uint8 or uint16 ``[H, W]`` / ``[H, W, C]`` image (RGB order)."""
    if image.dtype not in (np.uint8, np.uint16):
        raise ArtifactError("<memory>", f"PNG needs uint8 or uint16 pixels, got {image.dtype}")
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(_to_bgr(image)))
    if not ok:
        raise ArtifactError("<memory>", f"OpenCV could not encode a {image.shape} image as PNG")
    return buf.tobytes()


def write_png(path: Path, image: np.ndarray) -> None:
    """Write an 8- or 16-bit PNG atomically (RGB or RGBA order in memory)."""
    atomic_write_bytes(Path(path), encode_png(image))


def read_png(path: Path) -> np.ndarray:
    """Read a PNG as stored (uint8/uint16, RGB(A) order, ``[H, W]`` if grey).

    Raises:
        ArtifactError: if the file is missing or cannot be decoded.
    """
    path = Path(path)
    if not path.is_file():
        raise ArtifactError(path, "image file is missing")
    data = np.fromfile(path, dtype=np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if image is None:
        raise ArtifactError(path, "not a decodable image (truncated or corrupt?)")
    if image.ndim == 3:
        image = image[..., [2, 1, 0]] if image.shape[-1] == 3 else image[..., [2, 1, 0, 3]]
    return np.ascontiguousarray(image)


def write_exr(path: Path, image: np.ndarray, channel_names: tuple[str, ...] | None = None) -> None:
    """Write a float32 ``[H, W]`` or ``[H, W, C]`` EXR (zip) atomically via OpenImageIO."""
    import OpenImageIO as oiio

    path = Path(path)
    pixels = np.ascontiguousarray(image.astype(np.float32))
    if pixels.ndim == 2:
        pixels = pixels[..., None]  # never hand OIIO a 2-D array
    height, width, channels = pixels.shape
    spec = oiio.ImageSpec(width, height, channels, oiio.FLOAT)
    if channel_names is not None:
        if len(channel_names) != channels:
            raise ArtifactError(path, f"{len(channel_names)} channel names for {channels} channels")
        spec.channelnames = tuple(channel_names)
    spec.attribute("compression", "zip")
    tmp = path.with_name(f".{path.name}.tmp.exr")
    path.parent.mkdir(parents=True, exist_ok=True)
    out = oiio.ImageOutput.create(str(tmp))
    if out is None or not out.open(str(tmp), spec):
        raise ArtifactError(path, f"OpenImageIO cannot write EXR: {oiio.geterror()}")
    ok = out.write_image(pixels)
    out.close()
    if not ok:
        tmp.unlink(missing_ok=True)
        raise ArtifactError(path, f"OpenImageIO failed writing EXR: {oiio.geterror()}")
    tmp.replace(path)


def read_exr(path: Path, channel_names: tuple[str, ...] | None = None) -> np.ndarray:
    """Read an EXR as float32 ``[H, W, C]``, channels in ``channel_names`` order
    when given (OIIO does not keep the written order; index by name)."""
    import OpenImageIO as oiio

    path = Path(path)
    if not path.is_file():
        raise ArtifactError(path, "EXR file is missing")
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise ArtifactError(path, f"not a readable EXR: {oiio.geterror()}")
    try:
        spec = inp.spec()
        pixels = inp.read_image(oiio.FLOAT)
    finally:
        inp.close()
    if pixels is None:
        raise ArtifactError(path, "EXR pixel data could not be read")
    pixels = np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
    if channel_names is None:
        return pixels
    names = list(spec.channelnames)
    missing = [c for c in channel_names if c not in names]
    if missing:
        raise ArtifactError(path, f"EXR lacks channels {missing}; it has {names}")
    return pixels[..., [names.index(c) for c in channel_names]]


def _scene_image(path: Path, expected_wh: tuple[int, int] | None) -> np.ndarray:
    from pastel_core.errors import SceneError

    try:
        image = read_png(path)
    except ArtifactError as exc:
        raise SceneError(path, exc.problem) from None
    if expected_wh is not None and (image.shape[1], image.shape[0]) != tuple(expected_wh):
        raise SceneError(path, f"size {image.shape[1]}x{image.shape[0]} (WxH) but expected "
                               f"{expected_wh[0]}x{expected_wh[1]}")
    return image


def read_scene_rgb(path: Path, expected_wh: tuple[int, int] | None = None) -> np.ndarray:
    """A dataset's colour frame (PNG or JPEG, 8-bit RGB or RGBA) as uint8 RGB ``[H, W, 3]``.

    Raises:
        SceneError: naming the file when it is missing, undecodable, not 8-bit colour, or not
            ``expected_wh`` (W, H) in size.
    """
    from pastel_core.errors import SceneError

    image = _scene_image(path, expected_wh)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[-1] not in (3, 4):
        raise SceneError(path, f"image {image.shape} {image.dtype} but expected 8-bit RGB or RGBA")
    return np.ascontiguousarray(image[..., :3])


def read_scene_channel(path: Path, expected_wh: tuple[int, int] | None = None) -> np.ndarray:
    """A dataset's label or mask image: its first channel ``[H, W]`` as stored."""
    image = _scene_image(path, expected_wh)
    return np.ascontiguousarray(image[..., 0] if image.ndim == 3 else image)


def read_scene_mask(path: Path, expected_wh: tuple[int, int] | None = None) -> np.ndarray:
    """A dataset's 0/255 mask image as bool ``[H, W]`` (first channel > 0, as DyCheck reads ``covisible``)."""
    return read_scene_channel(path, expected_wh) > 0
