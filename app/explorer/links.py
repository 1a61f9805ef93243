"""Links that reproduce a view: the scene and the view in the page's URL query (issue 16).

The query keys are the Scene's field names (solver.fields), for example
``/?kind=drop&W=13&Ca=0.3&dx0=7.75``; a link holds the fields that differ from the Scene's
defaults (and ``kind`` always), so ``Scene.from_dict`` of its values is the scene. Four more
keys hold the view: ``streamlines`` (induced, co-moving, total, none), ``log_time`` (0 or 1),
``units`` and ``speed`` (the playback speed in τc per second, one of the menu's: 10, 2, 0.5, or
``max``; a class's link can open at a pace a room can follow). A link with no scene key keeps
the explorer's default scene. Contours cannot travel in a link: a scene with contours is
shared as its downloaded JSON.
"""
from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from urllib.parse import urlencode

from pairflow.app.run_cli import number_or_text
from pairflow.solver.fields import FIELDS, TABLE
from pairflow.solver.scene import Scene, SceneError
from pairflow.solver.units import UNIT_SYSTEMS

from .model import FIELDS_SHOWN, SPEEDS, ExplorerModel

__all__ = ["LINK_FIELDS", "VIEW_KEYS", "parse_query", "query_of", "search_of", "apply_link"]

LINK_FIELDS = tuple(k for k in FIELDS if TABLE[k].type != "contours")
VIEW_KEYS = ("streamlines", "log_time", "units", "speed")
_STREAMLINES = {v or "none": k for k, v in FIELDS_SHOWN.items()}  # "induced" → its label
_SPEEDS = {("max" if math.isinf(v) else f"{v:g}"): k for k, v in SPEEDS.items()}  # "0.5" → label
_NONE_WORDS = ("none", "null", "auto", "adaptive")
_INF_WORDS = ("inf", "+inf", "infinity", "unbounded")


def _value(name: str, text: str):
    """The value of scene field ``name`` written as ``text`` in a link."""
    f = TABLE[name]
    low = text.strip().lower()
    if f.type == "reals":
        return [number_or_text(t) for t in text.split(",") if t.strip()]
    if f.type == "choice":
        flags = {"true": True, "false": False, "1": True, "0": False}
        if any(isinstance(c, bool) for c in f.choices) and low in flags:
            return flags[low]
        return text
    if f.inf_is_none and low in _INF_WORDS:
        return "inf"
    if f.allow_none and low in _NONE_WORDS:
        return None
    return number_or_text(text)


def _text(value) -> str:
    """``value`` as a link writes it: floats in their shortest exact form, 13 for 13.0."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isinf(value):
            return "inf"
        return repr(value)[:-2] if value.is_integer() and abs(value) < 1e16 else repr(value)
    if isinstance(value, (list, tuple)):
        return ",".join(_text(v) for v in value)
    return str(value)


def _decode(values) -> str:
    """The last value of a query key (Tornado gives lists of bytes)."""
    if isinstance(values, (list, tuple)):
        values = values[-1] if values else ""
    return values.decode("utf-8", "replace") if isinstance(values, bytes) else str(values)


def parse_query(args: Mapping) -> tuple[Scene | None, dict]:
    """The scene (None if the link names no scene field) and the view parameters of a URL query
    (``{key: [bytes, ...]}`` as ``pn.state.session_args`` gives it, or ``{key: str}``).

    Raises :class:`SceneError` naming the key for an unknown key, a bad view value, or a scene
    the Scene refuses (its message names the value and the limit). Bokeh's own ``bokeh-*``
    keys are not the link's."""
    data: dict = {}
    view: dict = {}
    for key, raw in args.items():
        if key.startswith("bokeh-"):
            continue
        text = _decode(raw)
        if key in VIEW_KEYS:
            view.update(_view_value(key, text))
        elif key in LINK_FIELDS:
            data[key] = _value(key, text)
        else:
            close = difflib.get_close_matches(key, LINK_FIELDS + VIEW_KEYS, n=1, cutoff=0.5)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise SceneError(f"the link's key {key!r} is not a scene field or a view key{hint}; "
                             f"valid keys: {', '.join(LINK_FIELDS + VIEW_KEYS)}")
    scene = Scene.from_dict(data) if data else None
    return scene, view


def _view_value(key: str, text: str) -> dict:
    if key == "streamlines":
        if text not in _STREAMLINES:
            raise SceneError(f"the link's streamlines={text!r} is not one of "
                             f"{', '.join(_STREAMLINES)}")
        return {"field": _STREAMLINES[text]}
    if key == "log_time":
        flags = {"1": True, "true": True, "0": False, "false": False}
        if text.lower() not in flags:
            raise SceneError(f"the link's log_time={text!r} must be 0 or 1")
        return {"log_time": flags[text.lower()]}
    if key == "speed":
        if text.strip().lower() not in _SPEEDS:
            raise SceneError(f"the link's speed={text!r} is not one of {', '.join(_SPEEDS)} "
                             "(τc per second)")
        return {"speed": _SPEEDS[text.strip().lower()]}
    if text not in UNIT_SYSTEMS:
        raise SceneError(f"the link's units={text!r} is not one of {', '.join(UNIT_SYSTEMS)}")
    return {"units": text}


def query_of(scene: Scene, model: ExplorerModel | None = None) -> dict[str, str]:
    """The link's query for ``scene`` (its fields that differ from the Scene's defaults) and, with
    ``model``, the view parameters that differ from theirs. Raises :class:`SceneError` for a scene
    with contours, which no link can carry."""
    if scene.contours:
        raise SceneError("a scene with contours cannot be put in a link: share its downloaded "
                         "JSON (Scene (JSON) in the sidebar) instead")
    d = scene.to_dict()
    # kind always: a link without a scene key means the explorer's default scene, which is not
    # the Scene's defaults
    out = {k: _text(d[k]) for k in LINK_FIELDS if k == "kind" or d[k] != TABLE[k].default}
    if model is not None:
        p = model.param
        mode = FIELDS_SHOWN[model.field]
        if model.field != p.field.default:
            out["streamlines"] = mode or "none"
        if model.log_time != p.log_time.default:
            out["log_time"] = "1" if model.log_time else "0"
        if model.units != p.units.default:
            out["units"] = model.units
        if model.speed != p.speed.default:
            out["speed"] = next(k for k, v in _SPEEDS.items() if v == model.speed)
    return out


def search_of(scene: Scene, model: ExplorerModel | None = None) -> str:
    """``query_of`` as the URL's search string ("" for none; a scene with contours gives "")."""
    try:
        q = query_of(scene, model)
    except SceneError:
        return ""
    return "?" + urlencode(q) if q else ""


def apply_link(model: ExplorerModel, args: Mapping) -> bool:
    """Put a link's scene and view into ``model``; False if the link held nothing of ours. The
    scene is checked against the model's per-tab limits before it is shown. Raises
    :class:`SceneError` (the model unchanged) for a link that cannot be applied."""
    scene, view = parse_query(args)
    if scene is not None:
        model.limits.check(scene.to_dict())
        model.load(scene)
    if view:
        model.param.update(view)
    return scene is not None or bool(view)
