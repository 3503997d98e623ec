"""Small SVG pieces the server-rendered pictures share (diagram, network, timeline, RID)."""

from __future__ import annotations

#: The pictures' font attribute.
FONT = 'font-family="system-ui, sans-serif"'


def svg_text(
    x: float,
    y: float,
    text: str,
    size: int = 11,
    anchor: str = "middle",
    fill: str = "#1d232b",
    weight: str = "normal",
) -> str:
    """One ``<text>`` element at ``(x, y)``; ``text`` must already be escaped."""
    return (
        f'<text x="{x:.1f}" y="{y:.1f}" text-anchor="{anchor}" font-size="{size}" '
        f'font-weight="{weight}" fill="{fill}" {FONT}>{text}</text>'
    )
