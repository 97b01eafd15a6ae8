"""The legend of ``--categories``: a swatch and the name of each label, under a title, placed
as the colour bar of :mod:`hybridvr.cli.legend` is (outside the data, or ``--legend inside``)."""

from __future__ import annotations

import numpy as np

from .legend import _font, legend_band, text_colors


def draw_category_legend(image, entries, title, *, inside=False, background=(0, 0, 0)):
    """`image` ((H, W, 3) or (H, W, 4) uint8) with a legend of `entries` ([(label,
    name, (r, g, b))]) at its right, as :func:`hybridvr.cli.legend.draw_legend` places its
    colour bar: on a band added to the canvas (filled with `background`, transparent in an
    RGBA image), or `inside`, drawn over the image's right edge.

    Returns
    -------
    (image, x0)
        The new image and the first column of the legend (nothing left of it changed).

    Examples
    --------
    >>> out, x0 = draw_category_legend(np.zeros((120, 100, 3), np.uint8), [(1, "bone", (1, 1, 1))], "label")
    >>> out.shape[1] > 100, bool(out[:, :100].any()), x0 == 100
    (True, False, True)
    >>> out, x0 = draw_category_legend(np.zeros((120, 300, 3), np.uint8), [(1, "bone", (1, 1, 1))], "label",
    ...                                inside=True)
    >>> out.shape, bool(out[:, :x0].any()), bool(out[:, x0:].any())
    ((120, 300, 3), False, True)
    """
    from PIL import Image, ImageDraw

    height, width, channels = image.shape
    font = _font(max(8, round(0.04 * min(height, max(width, 200)))))
    measure = ImageDraw.Draw(Image.new("L", (1, 1)))

    def box(text):
        return measure.textbbox((0, 0), text, font=font, stroke_width=1)

    lines = [f"{label}  {name}" for label, name, _ in entries]
    line_height = max(box(t)[3] - box(t)[1] for t in lines + [title]) + 4
    swatch = max(6, line_height - 4)
    margin = max(4, round(0.02 * width))
    text_width = max(box(t)[2] for t in lines)
    band = margin + swatch + margin // 2 + text_width + margin
    band = max(band, box(title)[2] + 2 * margin)
    out, x0 = legend_band(image, band, inside=inside, background=background)
    pil = Image.fromarray(out)
    draw = ImageDraw.Draw(pil)
    alpha = (255,) if channels == 4 else ()
    white, black = text_colors(channels)
    y = margin
    draw.text((x0 + margin, y), title, font=font, fill=white, stroke_width=1, stroke_fill=black)
    y += line_height + margin // 2
    for (label, name, rgb), text in zip(entries, lines):
        if y + line_height > height:  # more labels than fit: the rest are left out
            break
        color = tuple(int(round(255 * c)) for c in rgb) + alpha
        draw.rectangle([x0 + margin, y, x0 + margin + swatch, y + swatch], fill=color, outline=(128,) * 3 + alpha)
        draw.text((x0 + margin + swatch + margin // 2, y), text, font=font, fill=white, stroke_width=1,
                  stroke_fill=black)
        y += line_height
    return np.asarray(pil), int(x0)
