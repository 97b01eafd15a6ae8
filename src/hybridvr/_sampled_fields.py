"""The field values the samplers read, with infinite values made samplable.

DESIGN's clamping rule sends a value beyond the transfer function's range to the range
end's colour and opacity. An infinite *cell* value obeys it as it is, but an infinite
*node* value does not survive interpolation: a weight of 0 gives 0 x inf = NaN, and +inf
and -inf in one cell give inf - inf = NaN, so the samples around an infinite node would
be dropped as NaN (transparent) instead of clamped. Kernel totals (float32) overflow in
the same way. So before sampling, each +inf is replaced by one finite *stand-in* far
above the field's finite range and each -inf by one far below it. Every interpolation,
node average or kernel average that an infinite value takes part in then lands beyond
the range end and clamps to it, for node and cell data, every data kind and every
sampler alike.

The stand-ins come from the field's global finite range (the scene pass's reduction),
so every rank replaces with the same numbers and images stay identical across rank
counts. The caller's arrays are never modified: a piece with infinite values gets a
copy of that field.

Examples
--------
>>> infinity_stand_ins(0.0, 2.0)
(-2e+20, 2e+20)
>>> replace_infinities(np.array([1.0, np.inf, -np.inf, np.nan]), (-2e20, 2e20))
(array([ 1.e+00,  2.e+20, -2.e+20,     nan]), 2)
"""

from __future__ import annotations

import numpy as np

#: How far beyond the finite range the stand-ins lie, in units of the range's scale
#: (its width, or its magnitude where that is larger). A sample next to an infinite
#: node stays inside the range only if the node's interpolation weight is below about
#: 1 / INFINITY_SPANS. Kernel totals are float32 sums of w (v - offset), w <= 400
#: (inverse_square's w(0)), so with fields of scale up to 1e10 they stay finite.
INFINITY_SPANS = 1e20


def infinity_stand_ins(lo, hi):
    """The finite values that stand for -inf and +inf in a field whose finite values
    span [lo, hi]: (lo - INFINITY_SPANS x scale, hi + INFINITY_SPANS x scale)."""
    scale = max(hi - lo, abs(lo), abs(hi)) or 1.0
    return lo - INFINITY_SPANS * scale, hi + INFINITY_SPANS * scale


def replace_infinities(values, stand_ins):
    """`values` with -inf and +inf replaced by ``stand_ins = (low, high)`` (a new array;
    `values` itself where nothing is infinite), and the number replaced. NaN stays NaN."""
    # min and max first: no temporary array for the (usual) all-finite field.
    lo, hi = values.min(initial=0.0), values.max(initial=0.0)
    if np.isfinite(lo) and np.isfinite(hi):
        return values, 0
    infinite = np.isinf(values)
    count = int(np.count_nonzero(infinite))
    if count == 0:  # NaN made min/max NaN
        return values, 0
    low, high = (np.float64(v) for v in stand_ins)
    return np.where(infinite, np.where(values > 0, high, low), values), count


def sampled_fields(piece, scene):
    """The scene's fields of `piece` as the samplers read them: a list of
    (values, per_node), one per ``scene.field_specs``, infinities replaced by the
    scene's stand-ins; and the number of infinite values replaced."""
    fields, replaced = [], 0
    for spec, stand_ins in zip(scene.field_specs, scene.infinity_stand_ins):
        field = piece.field(spec)
        values, count = replace_infinities(field.values, stand_ins)
        fields.append((values, field.per_node))
        replaced += count
    return fields, replaced
