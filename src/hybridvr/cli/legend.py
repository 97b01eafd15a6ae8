"""The colour bar of ``--legend``: a title, the colours from low (bottom) to high (top) and
:data:`TICKS` labelled ticks; outside the data (the image grows to the right, as
ParaView's scalar bar beside a view) or ``--legend inside`` (over the image's right edge).
"""

from __future__ import annotations

#: Labelled ticks of the bar, evenly spaced from the low end to the high end.
TICKS = 5


def _font(size):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: the fixed bitmap font
        return ImageFont.load_default()


def tick_labels(domain, log=False, count=TICKS):
    """[(fraction of the bar from its low end, label)] of `count` ticks over `domain` (the
    colour range as rendered: log10 values with `log`, labelled with the data values).

    Examples
    --------
    >>> [label for _, label in tick_labels((0.0, 2.0))]
    ['0', '0.5', '1', '1.5', '2']
    >>> [label for _, label in tick_labels((-2.0, 2.0), log=True)]
    ['0.01', '0.1', '1', '10', '100']
    """
    lo, hi = (float(v) for v in domain)
    return [(i / (count - 1), _legend_label(lo + (hi - lo) * i / (count - 1), log)) for i in range(count)]


def legend_band(image, band, *, inside=False, background=(0, 0, 0)):
    """(a copy of `image` with room for a legend `band` pixels wide, the legend's first
    column): outside, the image grows to the right by the band, filled with `background`
    (RGB floats in [0, 1]; transparent in an RGBA image); `inside`, the band is the
    image's right edge (at most the whole image). The colour bar and the category
    legend (:mod:`hybridvr.cli.category_legend`) both place themselves so.

    Examples
    --------
    >>> import numpy as np
    >>> out, x0 = legend_band(np.zeros((4, 6, 4), np.uint8), 3, background=(1, 0, 0))
    >>> out.shape, x0, out[0, 7].tolist()
    ((4, 9, 4), 6, [255, 0, 0, 0])
    >>> legend_band(np.zeros((4, 6, 3), np.uint8), 10, inside=True)[1]
    0
    """
    import numpy as np

    height, width, channels = image.shape[0], image.shape[1], image.shape[2]
    if inside:
        return np.array(image, copy=True), width - min(band, width)
    fill = np.round(np.clip(np.asarray(background, dtype=np.float64), 0, 1) * 255).astype(np.uint8)
    strip = np.zeros((height, band, channels), np.uint8)
    strip[..., :3] = fill  # alpha (RGBA) stays 0: the band is transparent like the background
    return np.concatenate([np.asarray(image), strip], axis=1), width


def text_colors(channels):
    """(white, black) of a legend's text and its outline, for an image of `channels` (3 or 4)."""
    return ((255, 255, 255, 255), (0, 0, 0, 255)) if channels == 4 else ((255, 255, 255), (0, 0, 0))


def draw_legend(image, colors, ticks, title, *, inside=False, background=(0, 0, 0)):
    """A copy of `image` ((H, W, 3) or (H, W, 4) uint8) with a colour bar.

    `colors` ((n, 3) floats in [0, 1], low to high) run from the bottom of the bar to its
    top; `ticks` ([(fraction, label)], as :func:`tick_labels` gives) are marked on its
    right side and labelled right of it; `title` is above it. Text is white outlined in
    black. Outside (the default) the image grows to the right by the legend's band,
    filled with `background` (RGB floats in [0, 1]; transparent in an RGBA image), and
    the image itself is unchanged; `inside` draws the band over the image's right edge.

    Returns
    -------
    (image, x0)
        The new image, and the first column of the legend (nothing left of it changed).

    Examples
    --------
    >>> import numpy as np
    >>> ticks = tick_labels((0.0, 1.0))
    >>> out, x0 = draw_legend(np.zeros((200, 300, 3), np.uint8), np.eye(3), ticks, "T")
    >>> out.shape[1] > 300, x0 == 300
    (True, True)
    >>> out, x0 = draw_legend(np.zeros((200, 300, 3), np.uint8), np.eye(3), ticks, "T", inside=True)
    >>> out.shape, bool(out[:, :x0].any()), bool(out[:, x0:].any())
    ((200, 300, 3), False, True)
    """
    import numpy as np
    from PIL import Image, ImageDraw

    height, width, channels = image.shape[0], image.shape[1], image.shape[2]
    font = _font(max(10, round(0.03 * height)))
    measure = ImageDraw.Draw(Image.new("L", (1, 1)))

    def box(text):
        return measure.textbbox((0, 0), text, font=font, stroke_width=1)

    margin = max(3, round(0.02 * height))
    bar = max(4, round(0.03 * height))
    tick = max(2, bar // 3)
    gap = max(2, margin // 2)
    label_boxes = [box(text) for _, text in ticks]
    label_width = max((b[2] - b[0] for b in label_boxes), default=0)
    label_height = max((b[3] - b[1] for b in label_boxes), default=0)
    t = box(title) if title else (0, 0, 0, 0)
    line = box("Hg")  # the title's line height, whatever its letters: the bar stays put
    band = max(2 * margin + bar + tick + gap + label_width, 2 * margin + t[2] - t[0])
    out, x0 = legend_band(image, band, inside=inside, background=background)
    bx0 = x0 + margin
    bx1 = bx0 + bar
    y0 = margin + (line[3] - line[1] + gap if title else 0) + label_height // 2 + 1
    y1 = height - margin - label_height // 2 - 1
    if y1 - y0 < 4:  # too small an image for text: the bar alone
        y0, y1, title, ticks = margin, height - margin, "", []
    ramp = np.asarray(colors, dtype=np.float64)
    rows = ramp[np.round(np.linspace(len(ramp) - 1, 0, max(y1 - y0, 1))).astype(int)]
    out[y0:y1, bx0:bx1, :3] = np.round(np.clip(rows, 0, 1) * 255).astype(np.uint8)[:, None, :]
    if channels == 4:
        out[y0:y1, bx0:bx1, 3] = 255
    pil = Image.fromarray(out)
    draw = ImageDraw.Draw(pil)
    white, black = text_colors(channels)
    draw.rectangle([bx0 - 1, y0 - 1, bx1, y1], outline=(128,) * channels)
    for (fraction, text), (left, top, _, bottom) in zip(ticks, label_boxes):
        y = round(y1 - 1 - fraction * (y1 - 1 - y0))
        draw.line([(bx1, y), (bx1 + tick - 1, y)], fill=white)
        draw.text((bx1 + tick + gap - left, y - (top + bottom) // 2), text, font=font, fill=white, stroke_width=1,
                  stroke_fill=black)
    if title:
        draw.text((bx0 - t[0], margin - line[1]), title, font=font, fill=white, stroke_width=1, stroke_fill=black)
    return np.asarray(pil), int(x0)


def _legend_label(value, log):
    return f"{10.0 ** value:.3g}" if log else f"{value:.4g}"
