"""The screen boxes of the scene's 3-D labels, computed in the page.

viser 1.1 draws labels on the GPU (no DOM element per label): each label's box is its anchor
point projected through the page's own camera, sized by the label's text in viser's label font
(12 CSS px, padding a fifth of a line) and placed by its anchor.
"""

from __future__ import annotations

import itertools

_BOXES = """(suffixes) => {
  const m = window.__viserMutable, tree = (t => typeof t.getState === 'function' ? t.getState() : t)(
    window.__viserSceneTree);
  const camera = m.camera, canvas = m.canvas || document.querySelector('canvas');
  const rect = canvas.getBoundingClientRect();
  const ctx = document.createElement('canvas').getContext('2d');
  ctx.font = '12px system-ui, -apple-system, "Segoe UI", Roboto, sans-serif';
  camera.updateMatrixWorld();
  const out = [];
  for (const [name, n] of Object.entries(tree)) {
    if (!n || !n.message || !suffixes.some(s => name.endsWith(s)) || !n.effectiveVisibility) continue;
    const parentName = name.slice(0, name.lastIndexOf('/'));
    const parent = m.nodeRefFromName[parentName] || m.nodeRefFromName[''];
    if (!parent) continue;
    parent.updateMatrixWorld(true);
    const p = n.message.props, pose = (m.nodePoseData && m.nodePoseData[name]) || {};
    const pos = pose.position || [0, 0, 0];
    const v = new camera.position.constructor(pos[0], pos[1], pos[2]);
    const world = parent.localToWorld(v);
    const ndc = world.clone().project(camera);
    if (ndc.z > 1) continue;
    const x = rect.left + (ndc.x + 1) / 2 * rect.width, y = rect.top + (1 - ndc.y) / 2 * rect.height;
    const metrics = ctx.measureText(p.text);
    const line = 12 * 1.2, pad = line * 0.2;
    const w = metrics.width + pad, h = line + pad;
    const [vert, horiz] = (p.anchor || 'center-center').split('-');
    const left = horiz === 'left' ? x : horiz === 'right' ? x - w : x - w / 2;
    const top = vert === 'top' ? y : vert === 'bottom' ? y - h : y - h / 2;
    out.push({text: p.text, left, top, width: w, height: h});
  }
  return out;
}"""


_POSITIONS = """(suffixes) => {
  const m = window.__viserMutable, tree = (t => typeof t.getState === 'function' ? t.getState() : t)(
    window.__viserSceneTree);
  const out = [];
  for (const [name, n] of Object.entries(tree)) {
    if (!n || !n.message || !suffixes.some(s => name.endsWith(s))) continue;
    const pose = (m.nodePoseData && m.nodePoseData[name]) || {};
    out.push([name, pose.position || [0, 0, 0]]);
  }
  return out;
}"""


def label_positions(page, suffixes: tuple[str, ...] = ("/channel_label", "/joint_label")) -> dict[str, list]:
    """Each label's position in the page's scene (scene units), by its scene-tree name."""
    return dict(page.evaluate(_POSITIONS, list(suffixes)))


def label_boxes(page, suffixes: tuple[str, ...] = ("/channel_label", "/joint_label")) -> list[dict]:
    """Text and screen box (CSS px: left, top, width, height) of every visible label."""
    return page.evaluate(_BOXES, list(suffixes))


def overlapping(boxes: list[dict], *, gap: float = 1.0) -> list[tuple[str, str]]:
    """The pairs of labels whose boxes overlap (or come within `gap` px)."""
    pairs = []
    for a, b in itertools.combinations(boxes, 2):
        if (
            a["left"] < b["left"] + b["width"] + gap
            and b["left"] < a["left"] + a["width"] + gap
            and a["top"] < b["top"] + b["height"] + gap
            and b["top"] < a["top"] + a["height"] + gap
        ):
            pairs.append((a["text"], b["text"]))
    return pairs
