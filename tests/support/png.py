"""PNG screenshots: a decoder for the formats Chromium writes, and colour statistics."""

from __future__ import annotations

import collections
import struct
import zlib
from dataclasses import dataclass

def decode_png(png: bytes) -> tuple[int, int, bytes]:
    """``(width, height, rgb)`` of an 8-bit, non-interlaced RGB or RGBA PNG (alpha dropped).

    Raises
    ------
    ValueError
        Not a PNG, or a format other than 8-bit RGB/RGBA without interlacing.
    """
    if png[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("png does not start with the PNG signature")
    i, idat, header = 8, [], None
    while i < len(png):
        n, kind = struct.unpack(">I4s", png[i:i + 8])
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", png[i + 8:i + 8 + n])
        elif kind == b"IDAT":
            idat.append(png[i + 8:i + 8 + n])
        i += 12 + n
    width, height, depth, colour, _, _, interlace = header
    if depth != 8 or colour not in (2, 6) or interlace:
        raise ValueError(f"png has bit depth {depth}, colour type {colour}, interlace {interlace}: "
                         "only 8-bit RGB (2) or RGBA (6) without interlacing is read")
    bpp = 3 if colour == 2 else 4
    stride = width * bpp
    raw = zlib.decompress(b"".join(idat))
    pixels = bytearray(stride * height)
    prev = bytes(stride)
    # Byte-wise addition mod 256 of whole rows as big integers (the "Up" filter, all Chromium's
    # fast screenshots use): add the low 7 bits, then XOR the top bits back in.
    low7 = int.from_bytes(b"\x7f" * stride, "big")
    top = int.from_bytes(b"\x80" * stride, "big")
    for y in range(height):
        kind, row = raw[y * (stride + 1)], raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)]
        if kind == 0:
            cur = row
        elif kind == 2:
            a, b = int.from_bytes(row, "big"), int.from_bytes(prev, "big")
            cur = (((a & low7) + (b & low7)) ^ ((a ^ b) & top)).to_bytes(stride, "big")
        elif kind in (1, 3, 4):
            out = bytearray(row)
            for x in range(stride):
                left = out[x - bpp] if x >= bpp else 0
                up = prev[x]
                if kind == 1:
                    pred = left
                elif kind == 3:
                    pred = (left + up) >> 1
                else:  # Paeth
                    up_left = prev[x - bpp] if x >= bpp else 0
                    p = left + up - up_left
                    pa, pb, pc = abs(p - left), abs(p - up), abs(p - up_left)
                    pred = left if pa <= pb and pa <= pc else up if pb <= pc else up_left
                out[x] = (out[x] + pred) & 0xFF
            cur = bytes(out)
        else:
            raise ValueError(f"png row {y} has filter type {kind}, not one of 0-4")
        pixels[y * stride:(y + 1) * stride] = cur
        prev = cur
    if bpp == 4:
        rgb = bytearray(width * height * 3)
        for c in range(3):
            rgb[c::3] = pixels[c::4]
        return width, height, bytes(rgb)
    return width, height, bytes(pixels)


@dataclass(frozen=True)
class PixelStats:
    """Colour statistics of a screenshot.

    Attributes
    ----------
    width, height : int
        Pixels.
    distinct_colours : int
        Distinct RGB values. A blank page has 1, the viewer's loading page 2, the viewer
        with no recording (welcome page) about 1000, a run recording at 1600x1000 about 13000.
    background : str
        The most common colour as ``#rrggbb``.
    background_fraction : float
        Share of pixels in the background colour.
    chromatic_fraction : float
        Share of pixels whose channels spread by at least ``chroma_min`` (max - min of R, G, B):
        plotted series, legends and 3-D arrows are coloured, the viewer's chrome is grey.
    tiles, chromatic_tiles : int
        The screenshot cut into ``tile_px`` squares, and how many hold at least
        ``min_tile_pixels`` chromatic pixels: data spreads over many, UI accents fill few.
    """

    width: int
    height: int
    distinct_colours: int
    background: str
    background_fraction: float
    chromatic_fraction: float
    tiles: int
    chromatic_tiles: int


def pixel_stats(png: bytes, *, tile_px: int = 100, chroma_min: int = 64, min_tile_pixels: int = 20) -> PixelStats:
    """Colour statistics of a PNG screenshot (see :class:`PixelStats`)."""
    if tile_px < 1 or not 0 < chroma_min <= 255 or min_tile_pixels < 1:
        raise ValueError(f"tile_px={tile_px}, chroma_min={chroma_min}, min_tile_pixels={min_tile_pixels}: "
                         "need tile_px >= 1, 0 < chroma_min <= 255, min_tile_pixels >= 1")
    width, height, rgb = decode_png(png)
    n = width * height
    # One 32-bit integer per pixel, so counting colours runs in C.
    rgbx = bytearray(4 * n)
    for c in range(3):
        rgbx[c::4] = rgb[c::3]
    pixels = memoryview(rgbx).cast("I")
    counts = collections.Counter(pixels)
    background, background_n = counts.most_common(1)[0]

    def spread(v):
        channels = (v & 0xFF, (v >> 8) & 0xFF, (v >> 16) & 0xFF)
        return max(channels) - min(channels)

    chromatic = {v for v in counts if spread(v) >= chroma_min}
    tiles = chromatic_tiles = 0
    for ty in range(0, height, tile_px):
        for tx in range(0, width, tile_px):
            tiles += 1
            x1 = min(tx + tile_px, width)
            k = sum(sum(1 for v in pixels[y * width + tx:y * width + x1] if v in chromatic)
                    for y in range(ty, min(ty + tile_px, height))) if chromatic else 0
            chromatic_tiles += k >= min_tile_pixels
    b = background.to_bytes(4, "little")
    return PixelStats(width=width, height=height, distinct_colours=len(counts),
                      background=f"#{b[0]:02x}{b[1]:02x}{b[2]:02x}", background_fraction=background_n / n,
                      chromatic_fraction=sum(counts[v] for v in chromatic) / n, tiles=tiles,
                      chromatic_tiles=chromatic_tiles)
