"""Text that fits the sidebar: labels measured with ``blf`` at the UI scale, wrapped to the
region's width, list rows split into columns sized by their text.

Blender truncates a label that is wider than its button with an ellipsis and gives Python no
widths of the layout it built, so the panels draw their text through :class:`Fit`, which
models the widths of the sidebar's columns from ``context.region.width`` and the UI scale
(the same constants Blender's layout uses: the widget unit, the tab strip, panel, box and list
margins) and measures every text with ``blf.dimensions`` in the UI font at that scale:

* :meth:`Fit.label` wraps a message into as many lines as the width needs (never a fixed
  character count);
* :meth:`Fit.columns` lays out one list row or one line of cells side by side, each column as
  wide as its text, dropping the optional cells (the row's tooltip-like extras) first when the
  row is too narrow;
* :meth:`Fit.prop` records the value a text field shows.

With :func:`start_recording` (the window harness, ``scripts/blender_window/drive.py``, turns it
on; it is no user setting) every drawn text is recorded as (panel, text, available width,
measured width), so a test can check that nothing is truncated. The pure helpers
(:func:`wrap_text`, :func:`column_widths`) take the measuring function, so they are tested
without a window.
"""
from __future__ import annotations

from collections.abc import Callable

import blf

FONT_ID = 0                 # Blender's UI font
DEFAULT_REGION_WIDTH = 292  # the sidebar's default width at UI scale 1 (no region: headless)
# The layout's margins, in widget units (U.widget_unit: 20 px at UI scale 1)
TAB_STRIP = 1.0             # the category tabs on the sidebar's edge
PANEL_MARGIN = 0.9          # panel border and inner space, each side
BOX_MARGIN = 0.5            # a box's border and inner space, each side
LIST_MARGIN = 1.4           # a list: its border, the scroll bar and the row's inner space
TEXT_PAD = 0.8              # a label's text margins (left + right)
ICON = 1.0                  # an icon before the text
COLUMN_GAP = 0.3            # between the columns of a split
PROPERTY_SPLIT = 0.4        # use_property_split: the labels' share of the width (Blender's)

#: (panel, kind, text, available) -> record, while recording (every redraw draws them again)
_records: dict | None = None


def start_recording() -> None:
    """Record every text the panels draw from now on (see :func:`recorded`)."""
    global _records
    _records = {}


def stop_recording() -> list[dict]:
    """Stop recording; the records made since :func:`start_recording`."""
    global _records
    out, _records = recorded(), None
    return out


def recorded() -> list[dict]:
    return list((_records or {}).values())


def _record(where: str, kind: str, text: str, available: float,
            measure: Callable[[str], float]) -> None:
    """Keep ``text`` with its column width, measured only while recording (a redraw outside the
    window harness measures nothing extra)."""
    if _records is not None:
        entry = {"panel": where, "kind": kind, "text": text,
                 "available": round(available, 1), "measured": round(measure(text), 1)}
        _records[(where, kind, text, entry["available"])] = entry


# -- pure helpers --------------------------------------------------------------------------
def wrap_text(text: str, width: float, measure: Callable[[str], float]) -> list[str]:
    """``text`` in lines no wider than ``width`` by ``measure`` (greedy, at spaces; a word wider
    than a line is broken between characters). Always at least one line."""
    lines: list[str] = []
    for paragraph in text.splitlines() or [""]:
        line = ""
        for word in paragraph.split():
            candidate = f"{line} {word}" if line else word
            if measure(candidate) <= width:
                line = candidate
                continue
            if line:
                lines.append(line)
            while measure(word) > width and len(word) > 1:
                cut = max(1, max(i for i in range(1, len(word) + 1)
                                 if i == 1 or measure(word[:i]) <= width))
                lines.append(word[:cut])
                word = word[cut:]
            line = word
        lines.append(line)
    return lines or [""]


def column_widths(needs: list[float], optional: list[bool], width: float,
                  gap: float = 0.0) -> list[float | None]:
    """Widths of side-by-side cells that need ``needs`` pixels in ``width``: the optional cells
    are dropped (None), last first, until the rest fit; the slack is shared out in proportion
    to the needs. When even the required cells do not fit they share ``width`` in proportion."""
    keep = [True] * len(needs)

    def total():
        shown = [n for n, k in zip(needs, keep, strict=True) if k]
        return sum(shown) + gap * max(0, len(shown) - 1)

    for i in reversed(range(len(needs))):
        if total() <= width:
            break
        if optional[i]:
            keep[i] = False
    shown = [n for n, k in zip(needs, keep, strict=True) if k]
    room = width - gap * max(0, len(shown) - 1)
    scale = room / sum(shown) if sum(shown) > 0 else 1.0
    return [n * scale if k else None for n, k in zip(needs, keep, strict=True)]


def ui_scale(context) -> float:
    """The effective UI scale (Preferences > Interface > Resolution Scale times the DPI)."""
    prefs = getattr(context, "preferences", None)
    return float(getattr(getattr(prefs, "system", None), "ui_scale", 1.0) or 1.0)


def font_points(context) -> float:
    """The UI widget font size in points at scale 1 (11 by default)."""
    try:
        return float(context.preferences.ui_styles[0].widget.points)
    except (AttributeError, IndexError, TypeError):
        return 11.0


def blf_measure(points: float, scale: float) -> Callable[[str], float]:
    """A function text -> width in pixels in the UI font at ``points`` x ``scale`` (blf); a
    per-character estimate when blf measures nothing (no GPU, e.g. the bpy module)."""
    size = points * scale

    def measure(text: str) -> float:
        blf.size(FONT_ID, size)
        width = blf.dimensions(FONT_ID, text)[0]
        if width <= 0.0 and text.strip():
            return 0.6 * size * len(text)
        return width

    return measure


class Fit:
    """The width (pixels) one layout column has inside a sub-panel of the sidebar, and the
    drawing of text into it."""

    def __init__(self, context, where: str, width: float | None = None, measure=None,
                 scale: float | None = None):
        self.where = where
        self.scale = ui_scale(context) if scale is None else scale
        self.unit = 20.0 * self.scale
        self.measure = measure or blf_measure(font_points(context), self.scale)
        if width is None:
            region = getattr(context, "region", None)
            region_width = getattr(region, "width", 0) if region is not None else 0
            if region is None or getattr(region, "type", 'UI') != 'UI' or region_width <= 0:
                region_width = DEFAULT_REGION_WIDTH * self.scale
            width = region_width - (TAB_STRIP + 2 * PANEL_MARGIN) * self.unit
        self.width = max(1.0, float(width))

    def _with(self, width: float) -> Fit:
        return Fit(None, self.where, width=width, measure=self.measure, scale=self.scale)

    def box(self) -> Fit:
        """The width inside a box drawn in this column."""
        return self._with(self.width - 2 * BOX_MARGIN * self.unit)

    def list_row(self, side_buttons: int = 0) -> Fit:
        """The width of one row of a template_list drawn in this column (with ``side_buttons``
        icon buttons beside the list)."""
        return self._with(self.width - (LIST_MARGIN + side_buttons * ICON) * self.unit)

    def part(self, factor: float, aligned: bool = False) -> Fit:
        """A ``split(factor)`` column of this width (``aligned``: a split with align=True)."""
        return self._with(self.width * factor - (0.0 if aligned else COLUMN_GAP * self.unit / 2))

    def part_minus(self, icon_buttons: int) -> Fit:
        """The width left beside ``icon_buttons`` icon-only buttons in a row."""
        return self._with(self.width - icon_buttons * ICON * self.unit)

    def record(self, kind: str, text: str, icon: str = 'NONE') -> None:
        """Record a text Blender draws by itself (a list cell, a field) in this width."""
        _record(self.where, kind, text, self.text_room(icon), self.measure)

    def split_label(self, layout, text: str) -> None:
        """Record the label ``use_property_split`` draws in its label column for ``text``."""
        self.part(PROPERTY_SPLIT).record("split label", text)

    def split_prop(self, layout, data, name: str, text: str | None = None, **kw) -> None:
        """``layout.prop`` in a ``use_property_split`` layout; records its label in the label
        column (a checkbox's beside the box in the value column; a vector's first row "X")."""
        prop = data.bl_rna.properties[name]
        label = prop.name if text is None else text
        if text is None:
            layout.prop(data, name, **kw)
        else:
            layout.prop(data, name, text=text, **kw)
        if prop.type == 'BOOLEAN' and not getattr(prop, "is_array", False):
            self.part(1.0 - PROPERTY_SPLIT).record("checkbox", label, 'CHECKBOX_HLT')
            return
        if getattr(prop, "is_array", False) and getattr(prop, "array_length", 0) > 1:
            label += " X"
        self.part(PROPERTY_SPLIT).record("split label", label)

    def operator(self, layout, idname: str, text: str, icon: str = 'NONE', of: int = 1, **kw):
        """``layout.operator`` with ``text``, one of ``of`` buttons sharing this width."""
        layout.operator(idname, text=text, icon=icon, **kw)
        self._with(self.width / of).record("button", text, icon)

    def need(self, text: str, icon: str = 'NONE') -> float:
        """Pixels a label needs: the text, its margins, the icon."""
        return self.measure(text) + (TEXT_PAD + (ICON if icon != 'NONE' else 0.0)) * self.unit

    def text_room(self, icon: str = 'NONE', width: float | None = None) -> float:
        width = self.width if width is None else width
        return width - (TEXT_PAD + (ICON if icon != 'NONE' else 0.0)) * self.unit

    def label(self, layout, text: str, icon: str = 'NONE', wrap: bool = True) -> int:
        """Draw ``text``, wrapped to the width (the icon on the first line only); the number of
        lines."""
        room = self.text_room(icon)
        lines = wrap_text(text, room, self.measure) if wrap else [text]
        col = layout.column(align=True) if len(lines) > 1 else layout
        for i, line in enumerate(lines):
            line_icon = icon if i == 0 else 'NONE'
            line_room = room if i == 0 else self.text_room(icon) if icon == 'NONE' else room
            col.label(text=line, icon=line_icon)
            _record(self.where, "label", line, line_room, self.measure)
        return len(lines)

    def columns(self, layout, cells: list[tuple[str, str, bool]]) -> list:
        """Side-by-side labels (text, icon, optional) in one row, each column as wide as its
        text; the optional ones go first when the row is too narrow. Returns the layouts of the
        cells drawn (None for a dropped cell) so a caller can add to them."""
        needs = [self.need(t, i) for t, i, _ in cells]
        widths = column_widths(needs, [o for _, _, o in cells], self.width)   # aligned: no gap
        shown = [(c, w) for c, w in zip(cells, widths, strict=True) if w is not None]
        out, rest, left = [], layout.row(align=True), self.width
        for n, ((text, icon, _), w) in enumerate(shown):
            if n < len(shown) - 1:
                split = rest.split(factor=max(0.05, min(0.95, w / left)), align=True)
                cell, rest = split.row(align=True), split.row(align=True)
                left -= w
            else:
                cell = rest
            cell.label(text=text, icon=icon)
            _record(self.where, "cell", text, self.text_room(icon, w), self.measure)
            out.append(cell)
        return out

    def prop(self, layout, data, name: str, **kwargs) -> None:
        """``layout.prop`` of a text or enum field that fills this column; records the value it
        shows (with its label when it has one)."""
        layout.prop(data, name, **kwargs)
        value = getattr(data, name, "")
        shown = str(value if not hasattr(value, "name") else value.name)
        label = kwargs.get("text")
        if label is None:
            label = data.bl_rna.properties[name].name if hasattr(data, "bl_rna") else ""
        text = f"{label}  {shown}" if label else shown
        _record(self.where, "prop", text, self.text_room(kwargs.get("icon", 'NONE')), self.measure)


def text_field(layout, fit: Fit, data, name: str, placeholder: str = "",
               icon: str = 'NONE') -> None:
    """A text field with no label filling ``fit``'s width; ``placeholder`` shows (greyed) while
    it is empty (``UILayout.prop(placeholder=)``, Blender 4.1+)."""
    try:
        layout.prop(data, name, text="", placeholder=placeholder, icon=icon)
    except TypeError:   # an older Blender: no placeholder
        layout.prop(data, name, text="", icon=icon)
    fit.record("field", getattr(data, name, "") or placeholder, icon)
