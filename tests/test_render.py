"""PNG encoding round trip and an offscreen MuJoCo picture of a known scene."""

import struct
import zlib

import numpy as np

from bgr.png import encode_png


def decode_rgb_png(data: bytes) -> np.ndarray:
    """Independent decoder for the subset encode_png writes (8-bit RGB, filter 0)."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, size = 8, b"", None
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind, payload = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + length]
        (crc,) = struct.unpack(">I", data[pos + 8 + length:pos + 12 + length])
        assert crc == zlib.crc32(kind + payload)
        if kind == b"IHDR":
            size = struct.unpack(">II", payload[:8])
        elif kind == b"IDAT":
            idat += payload
        pos += 12 + length
    w, h = size
    rows = np.frombuffer(zlib.decompress(idat), dtype=np.uint8).reshape(h, 1 + 3 * w)
    assert np.all(rows[:, 0] == 0)
    return rows[:, 1:].reshape(h, w, 3)


def test_png_round_trip():
    img = np.random.default_rng(0).integers(0, 256, size=(7, 11, 3), dtype=np.uint8)
    assert np.array_equal(decode_rgb_png(encode_png(img)), img)


def test_offscreen_render_shows_the_red_object_at_the_image_centre():
    from bgr.backends import make_backend
    from bgr.backends.mujoco.render import WorldRenderer
    from bgr.objects.spec import ObjectSpec
    from bgr.robot.loader import load_robot
    from bgr.scene import SceneSpec

    spec = load_robot("default")
    box = ObjectSpec("red", "box", (0.03, 0.03, 0.03), rgba=(1.0, 0.0, 0.0, 1.0))
    with make_backend("mujoco", SceneSpec(robot=spec, objects=(box,)), 1, num_threads=1) as be:
        be.reset(np.arange(1), spec.home[None], np.array([[0.6, -0.2, 0.03, 1.0, 0.0, 0.0, 0.0]]))
        r = WorldRenderer(be, 0, 160, 120)
        img = r.render(lookat=(0.6, -0.2, 0.03), distance=0.4, elevation=-60).astype(int)
        r.close()
    red = (img[..., 0] > 120) & (img[..., 1] < 80) & (img[..., 2] < 80)
    ys, xs = np.nonzero(red)
    assert red.sum() > 200                                     # the box fills part of the view
    assert abs(xs.mean() - 80) < 15 and abs(ys.mean() - 60) < 15   # ... at the look-at point
