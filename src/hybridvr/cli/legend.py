"""The colour bar of ``--legend``, drawn into the PNG."""

from __future__ import annotations


def _font(size):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: the fixed bitmap font
        return ImageFont.load_default()


def draw_legend(image, colors, low, high, title):
    """Draw a colour bar into a copy of `image` ((H, W, 3) or (H, W, 4) uint8) at its right edge.

    The bar is about 4% of the width, `colors` ((n, 3) floats in [0, 1], low to high)
    running from the bottom to the top, the labels `low` and `high` at its ends on its
    left and `title` above it, in white with a black outline.

    Returns
    -------
    (image, x0)
        The new image, and the first column of the band drawn in (nothing left of it changed).

    Examples
    --------
    >>> import numpy as np
    >>> out, x0 = draw_legend(np.zeros((200, 300, 3), np.uint8), np.eye(3), "0", "1", "f")
    >>> bool(out[:, :x0].any()), bool(out[:, x0:].any()), x0 > 200
    (False, True, True)
    """
    import numpy as np
    from PIL import Image, ImageDraw

    height, width = image.shape[:2]
    channels = image.shape[2]
    margin = max(2, round(0.02 * width))
    bar = max(3, round(0.04 * width))
    font = _font(max(8, round(0.03 * height)))
    measure = ImageDraw.Draw(Image.new("L", (1, 1)))

    def box(text):
        return measure.textbbox((0, 0), text, font=font, stroke_width=1)

    x1 = width - margin
    x0 = max(0, x1 - bar)
    t = box(title)
    lo_box, hi_box = box(low), box(high)
    gap = max(2, margin // 2)
    y0 = margin + (t[3] - t[1]) + gap + (hi_box[3] - hi_box[1]) // 2 + 1
    y1 = height - margin - (lo_box[3] - lo_box[1]) // 2 - 1
    if y1 - y0 < 4:  # too small an image for a title: the bar alone
        y0, y1, title = margin, height - margin, ""
    out = np.array(image, copy=True)
    ramp = np.asarray(colors, dtype=np.float64)
    rows = ramp[np.round(np.linspace(len(ramp) - 1, 0, max(y1 - y0, 1))).astype(int)]
    out[y0:y1, x0:x1, :3] = np.round(np.clip(rows, 0, 1) * 255).astype(np.uint8)[:, None, :]
    if channels == 4:
        out[y0:y1, x0:x1, 3] = 255
    pil = Image.fromarray(out)
    draw = ImageDraw.Draw(pil)
    white, black = ((255, 255, 255, 255), (0, 0, 0, 255)) if channels == 4 else ((255, 255, 255), (0, 0, 0))
    left = max(0, x0 - 1)
    draw.rectangle([left, max(0, y0 - 1), min(width - 1, x1), min(height - 1, y1)], outline=(128,) * channels)
    texts = [(high, hi_box, x0 - gap, y0), (low, lo_box, x0 - gap, y1)]
    for text, (l, tt, r, b), right, centre in texts:
        x, y = right - r, centre - (tt + b) // 2
        draw.text((x, y), text, font=font, fill=white, stroke_width=1, stroke_fill=black)
        left = min(left, x + l)
    if title:
        x, y = x1 - t[2], margin - t[1]
        draw.text((x, y), title, font=font, fill=white, stroke_width=1, stroke_fill=black)
        left = min(left, x + t[0])
    return np.asarray(pil), max(0, int(left))


def _legend_label(value, log):
    return f"{10.0 ** value:.3g}" if log else f"{value:.4g}"
