"""One colour per method in every figure and recording: by the method's name, so that a
method keeps its colour in a figure that lacks some of the others."""

from __future__ import annotations

METHOD_RGB = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40),
              (148, 103, 189), (140, 86, 75), (227, 119, 194), (127, 127, 127))
"""The palette (matplotlib's first eight)."""

NAMED_METHODS = ("full", "chained-flow", "no-depth", "no-longterm", "no-cadex")
"""Methods with a fixed colour, the palette's first ones in this order ("ompp", the eval's
name of the full model, shares "full"'s)."""

ALIASES = {"ompp": "full"}


def method_of(label: str) -> str:
    """The method a label names: itself, or the named method (or alias) it ends with after
    a space ("teaching-scene-495 no-depth" -> "no-depth"), so that a clip's seed spread
    takes its method's colour."""
    key = ALIASES.get(label, label)
    if key in NAMED_METHODS:
        return key
    ends = [m for m in (*NAMED_METHODS, *ALIASES) if label.endswith(" " + m)]
    if not ends:
        return label
    longest = max(ends, key=len)
    return ALIASES.get(longest, longest)


def method_colours(methods) -> dict[str, tuple[int, int, int]]:
    """{method: (r, g, b)} for the names in ``methods``: the named ones (and labels that end
    with one, ``method_of``) their fixed colour, any other the palette's next free one, in
    order of first appearance."""
    out, free = {}, METHOD_RGB[len(NAMED_METHODS):]
    k = 0
    for m in dict.fromkeys(methods):
        key = method_of(m)
        if key in NAMED_METHODS:
            out[m] = METHOD_RGB[NAMED_METHODS.index(key)]
        else:
            out[m] = free[k % len(free)]
            k += 1
    return out
