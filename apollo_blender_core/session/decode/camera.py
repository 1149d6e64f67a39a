"""Camera messages CDR -> numpy: ``sensor_msgs/msg/CameraInfo``, ``Image`` and ``CompressedImage``.

An Image's pixels are one strided view of its data (``step`` bytes per row, so row padding is skipped), in the
byte order ``is_bigendian`` names, copied into a native ``(height, width, channels)`` array in the encoding's own
channel order (``bgr8`` stays BGR). A CompressedImage keeps its JPEG/PNG bytes; :func:`compressed_pixels` decodes
them with Pillow, an optional dependency needed only for that.
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.session.decode.cdr_cursor import CdrCursor, MalformedMessageError

CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE_TYPE = "sensor_msgs/msg/CompressedImage"

#: named encodings (sensor_msgs/image_encodings.hpp) -> (numpy kind, channels)
_NAMED_ENCODINGS = {
    "rgb8": ("u1", 3), "bgr8": ("u1", 3), "rgba8": ("u1", 4), "bgra8": ("u1", 4),
    "rgb16": ("u2", 3), "bgr16": ("u2", 3), "rgba16": ("u2", 4), "bgra16": ("u2", 4),
    "mono8": ("u1", 1), "mono16": ("u2", 1), "yuv422": ("u1", 2), "uyvy": ("u1", 2), "yuv422_yuy2": ("u1", 2),
    "yuyv": ("u1", 2),
}
_TYPED_ENCODING = re.compile(r"(8|16|32|64)([USF])C([1-9]\d*)?")
_BAYER_ENCODING = re.compile(r"bayer_(rggb|bggr|gbrg|grbg)(8|16)")
_KINDS = {"U": "u", "S": "i", "F": "f"}


@dataclass(frozen=True)
class CameraInfo:
    """A camera's calibration.

    Attributes:
        K: (3, 3) intrinsics; ``R``: (3, 3) rectification; ``P``: (3, 4) projection of the rectified image.
        D: (k,) distortion coefficients of ``distortion_model`` (``plumb_bob``, ``rational_polynomial``, ...).
        binning: (x, y); ``roi``: (x_offset, y_offset, height, width) and ``do_rectify``.
    """

    frame_id: str
    stamp_ns: int
    width: int
    height: int
    distortion_model: str
    D: NDArray[np.float64]
    K: NDArray[np.float64]
    R: NDArray[np.float64]
    P: NDArray[np.float64]
    binning: tuple[int, int]
    roi: tuple[int, int, int, int]
    do_rectify: bool


@dataclass(frozen=True)
class Image:
    """Pixels ``(height, width, channels)`` of the encoding's type (uint8, uint16, float32, ...), native order."""

    frame_id: str
    stamp_ns: int
    encoding: str
    pixels: NDArray[Any]

    @property
    def height(self) -> int:
        return int(self.pixels.shape[0])

    @property
    def width(self) -> int:
        return int(self.pixels.shape[1])


@dataclass(frozen=True)
class CompressedImage:
    """``format`` as sent (``jpeg``, ``png``, ``bgr8; jpeg compressed bgr8``, ``16UC1; compressedDepth png``) and
    the compressed bytes."""

    frame_id: str
    stamp_ns: int
    format: str
    data: bytes


def pixel_layout(encoding: str) -> tuple[np.dtype[Any], int]:
    """(little-endian numpy type, channels) of an image encoding.

    Raises:
        MalformedMessageError: an encoding that is not one of sensor_msgs' image encodings.
    """
    named = _NAMED_ENCODINGS.get(encoding)
    if named is not None:
        return np.dtype("<" + named[0]), named[1]
    bayer = _BAYER_ENCODING.fullmatch(encoding)
    if bayer is not None:
        return np.dtype("<u1" if bayer.group(2) == "8" else "<u2"), 1
    typed = _TYPED_ENCODING.fullmatch(encoding.upper())
    if typed is not None and not (typed.group(2) == "F" and typed.group(1) in ("8", "16")):
        bits, kind, channels = typed.groups()
        return np.dtype(f"<{_KINDS[kind]}{int(bits) // 8}"), int(channels or 1)
    raise MalformedMessageError(
        f"unknown image encoding {encoding!r} (expected rgb8, bgr8, rgba8, bgra8, mono8, mono16, rgb16, ..., "
        "bayer_rggb8, yuv422, or 8UC1 .. 64FC4)"
    )


SHOWN_ENCODINGS = "rgb8, bgr8, mono8, mono16 or a single-channel depth image"
"""The image encodings a display can show, in words (what :func:`shown_as` accepts)."""


def shown_as(encoding: str, dtype: np.dtype[Any], channels: int) -> str | None:
    """How pixels of ``encoding`` (numpy ``dtype``, ``channels`` per pixel) are shown: ``"colour"`` (8- and 16-bit
    rgb, bgr, mono and 8UC encodings, as they are), ``"stretched"`` (any other single-channel image, from its finite
    minimum to maximum, as RViz does), or None (Bayer, YUV, multi-channel non-colour: not shown)."""
    name = encoding.lower()
    colour = name.startswith(("rgb", "bgr", "mono", "8uc"))
    if colour and dtype in (np.uint8, np.uint16) and channels in (1, 3, 4):
        return "colour"
    return "stretched" if channels == 1 else None


def decode_camera_info(data: bytes) -> CameraInfo:
    """Decode one CameraInfo CDR message (raises MalformedMessageError on bad bytes)."""
    cur = CdrCursor(data, CAMERA_INFO_TYPE)
    frame_id, stamp_ns = cur.header()
    height, width = cur.values("II")
    model = cur.string()
    D = cur.sequence("f8")
    K = cur.array("f8", 9).reshape(3, 3)
    R = cur.array("f8", 9).reshape(3, 3)
    P = cur.array("f8", 12).reshape(3, 4)
    binning_x, binning_y, x_offset, y_offset, roi_height, roi_width = cur.values("6I")
    return CameraInfo(frame_id, stamp_ns, width, height, model, D, K, R, P, (binning_x, binning_y),
                      (x_offset, y_offset, roi_height, roi_width), cur.u8() != 0)


def decode_image(data: bytes) -> Image:
    """Decode one Image CDR message.

    Raises:
        MalformedMessageError: truncated bytes, an unknown encoding, a ``step`` shorter than one row of pixels, or
            data other than ``height * step`` bytes.
    """
    cur = CdrCursor(data, IMAGE_TYPE)
    frame_id, stamp_ns = cur.header()
    height, width = cur.values("II")
    encoding = cur.string()
    big_endian = cur.u8() != 0
    step = cur.u32()
    start, size = cur.blob()
    try:
        item, channels = pixel_layout(encoding)
    except MalformedMessageError as error:
        cur.fail(str(error))
    row = width * channels * item.itemsize
    if step < row:
        cur.fail(f"step {step} is shorter than a row of {width} {encoding} pixels ({row} bytes)")
    if size != height * step:
        cur.fail(f"{size} data bytes for {height} rows of step {step} (expected {height * step})")
    if big_endian:
        item = item.newbyteorder(">")
    if height * width == 0:
        return Image(frame_id, stamp_ns, encoding, np.zeros((height, width, channels), item.newbyteorder("=")))
    view: NDArray[Any] = np.ndarray((height, width, channels), item, buffer=data, offset=start,
                      strides=(step, channels * item.itemsize, item.itemsize))
    return Image(frame_id, stamp_ns, encoding, view.astype(item.newbyteorder("="), order="C"))


def decode_compressed_image(data: bytes) -> CompressedImage:
    """Decode one CompressedImage CDR message (the compressed bytes stay compressed)."""
    cur = CdrCursor(data, COMPRESSED_IMAGE_TYPE)
    frame_id, stamp_ns = cur.header()
    fmt = cur.string()
    start, size = cur.blob()
    return CompressedImage(frame_id, stamp_ns, fmt, bytes(data[start : start + size]))


#: compressedDepth images start with a 12-byte header (format int32, two float32 depth parameters) before the PNG
_COMPRESSED_DEPTH_HEADER = 12


def compressed_pixels(image: CompressedImage) -> NDArray[Any]:
    """The pixels of a CompressedImage, ``(height, width, channels)`` (uint8, or uint16 for 16-bit PNG), decoded
    with Pillow. JPEG and PNG hold colour in RGB order whatever ``format`` says about the source encoding.

    Raises:
        MalformedMessageError: Pillow is not installed, or the bytes are not an image it can read.
    """
    try:
        from PIL import Image as PILImage
        from PIL import UnidentifiedImageError
    except ImportError:
        raise MalformedMessageError(
            "decoding CompressedImage pixels needs Pillow (pip install pillow); the compressed bytes are in .data"
        ) from None
    payload = image.data[_COMPRESSED_DEPTH_HEADER:] if "compresseddepth" in image.format.lower() else image.data
    try:
        with PILImage.open(io.BytesIO(payload)) as opened:
            pixels = np.asarray(opened)
    except UnidentifiedImageError:
        raise MalformedMessageError(f"CompressedImage ({image.format!r}) bytes of {len(payload)} are not an image "
                                    "file Pillow reads (JPEG, PNG, ...)") from None
    except (OSError, ValueError, SyntaxError, EOFError, PILImage.DecompressionBombError) as error:
        raise MalformedMessageError(f"CompressedImage ({image.format!r}) bytes of {len(payload)} do not "
                                    f"decompress: {error}") from None
    return pixels[:, :, None] if pixels.ndim == 2 else pixels


DECODERS = {CAMERA_INFO_TYPE: decode_camera_info, IMAGE_TYPE: decode_image,
            COMPRESSED_IMAGE_TYPE: decode_compressed_image}
