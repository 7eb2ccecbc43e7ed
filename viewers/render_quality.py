"""Render quality: multisample anti-aliasing on or off, defaulting to off on software OpenGL.

Software rasterisers (Mesa's llvmpipe and softpipe, swrast) shade every sample on the CPU:
4× multisampling about halves the frame rate there, so the default is off on them and on
with a GPU. `opengl_renderer` reads the GL renderer string of a render window that has a
context (after its first render).
"""

from __future__ import annotations

import re

ANTIALIAS_SAMPLES = 4
_SOFTWARE = re.compile(r"llvmpipe|softpipe|swrast|software|^mesa (offscreen|x11)", re.IGNORECASE)


def opengl_renderer(render_window) -> str:
    """The ``GL_RENDERER`` string of a VTK render window (``""`` before it has a context)."""
    report = render_window.ReportCapabilities() or ""
    match = re.search(r"OpenGL renderer string:\s*(.+)", report)
    return match.group(1).strip() if match else ""


def is_software_renderer(renderer: str) -> bool:
    """Whether a ``GL_RENDERER`` string names a CPU rasteriser (``"llvmpipe (LLVM 15…)"``)."""
    return bool(_SOFTWARE.search(renderer.strip()))


def default_antialias(renderer: str) -> bool:
    """Anti-aliasing by default: on, unless the OpenGL renders in software."""
    return not is_software_renderer(renderer)


def set_antialias(render_window, enabled: bool) -> None:
    """Turn multisampling on (`ANTIALIAS_SAMPLES`) or off; takes effect at the next render."""
    render_window.SetMultiSamples(ANTIALIAS_SAMPLES if enabled else 0)
