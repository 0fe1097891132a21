"""The demo object class: the red 0.20 m box of rangecfg synth's scenes, as a config's [[object]] finds it.

One definition for the box the presets render (synth), the configs that detect it (the tests, make bench,
examples/demo-mono.toml, which a test compares with it) and the template of rangecfg config init. A caller
that needs other values derives them from this one with red_box(...) and says why where it does.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import tomlkit

# The synth paint (synth.COLOURS) the box is rendered in.
PAINT = "red"

# Its class, keys as in the config's [[object]] table. OpenCV HSV: a min H above the max H wraps through
# red; S and V floors that every pixel of the rendered box clears at the presets' exposure.
RED_BOX: dict[str, Any] = {
    "name": "red_box",
    "hsv_min": [170, 120, 50],
    "hsv_max": [10, 255, 255],
    "size_m": 0.20,
}


def red_box(*, s_min: int | None = None, v_min: int | None = None, **keys: Any) -> dict[str, Any]:
    """The class with its S or V floor, or any other key, replaced (keys not in RED_BOX are added)."""
    obj = {**RED_BOX, **keys}
    h, s, v = obj["hsv_min"]
    obj["hsv_min"] = [h, s if s_min is None else s_min, v if v_min is None else v_min]
    return obj


def object_toml(obj: Mapping[str, Any] = RED_BOX) -> str:
    """The [[object]] table of obj as TOML text, one key a line in obj's order (tests cite config lines)."""
    return "[[object]]\n" + "".join(f"{k} = {tomlkit.item(v).as_string()}\n" for k, v in obj.items())
