"""The HTML page of a drawn scene: meshcat's viewer script inline, then the scene's meshcat
commands (base64 of msgpack) replayed in order when the page opens, and a legend naming what is
drawn. The page loads nothing (no network, no server). The drawing: :mod:`haptic_pin.view.draw`.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import numpy as np

from .scene import ViewScene

__all__ = ["legend_text", "page_document"]


def page_document(scene: ViewScene, commands: list[bytes]) -> str:
    import meshcat

    script = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")
    packed = json.dumps([base64.b64encode(c).decode("ascii") for c in commands])
    info = json.dumps({"frames": scene.n_frames, "duration": float(scene.time[-1] - scene.time[0]),
                       "commands": len(commands), "title": scene.title})
    legend = html.escape(legend_text(scene))
    title = html.escape(scene.title or "haptic view")
    return f"""<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#haptic-legend {{ position: absolute; left: 8px; bottom: 8px; max-width: 60vw; padding: 4px 8px;
  font: 12px sans-serif; color: #222; background: rgba(255, 255, 255, 0.8); border-radius: 4px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="haptic-legend">{legend}</div>
<script>
{script}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
window.hapticView = {info};
(function () {{
  // the scene's meshcat commands, in the order they were made (base64 of msgpack)
  var commands = {packed};
  for (var i = 0; i < commands.length; i++) {{
    var text = atob(commands[i]);
    var bytes = new Uint8Array(text.length);
    for (var j = 0; j < text.length; j++) bytes[j] = text.charCodeAt(j);
    viewer.handle_command_bytearray(bytes);
  }}
  window.hapticView.ready = true;
}})();
</script>
</body>
</html>
"""


def legend_text(scene: ViewScene) -> str:
    parts = [scene.title] if scene.title else []
    parts.append(f"tool frame {scene.tool_frame} (x red, y green, z blue); joint axes orange (prismatic purple)")
    if scene.loop_names:
        parts.append("loop closures yellow")
    if len(scene.workspace_edges):
        parts.append("workspace box grey")
    if scene.environment is not None:
        names = {"path": "urethra path pink", "wall": "wall grey", "sphere": "sphere grey"}
        parts.append(names[scene.environment.kind])
    if scene.force_desired is not None:
        parts.append("force at the tool: desired green (wide), rendered orange, "
                     f"1 N = {1000 * scene.force_scale:.3g} mm")
    if scene.saturated is not None:
        parts.append(f"drives saturated: red ({int(np.count_nonzero(scene.saturated))} of {scene.n_frames} frames)")
    if scene.n_frames > 1:
        duration = scene.time[-1] - scene.time[0]
        parts.append(f"{scene.n_frames} frames over {duration:.3g} s (Open Controls > Animations)")
    return "; ".join(parts)
