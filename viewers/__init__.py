"""PyVista scenes for `core.motion.Motion` clips.

Viewers render into any pyvista plotter (an off-screen ``pyvista.Plotter`` or the app's
``pyvistaqt.QtInteractor``). They never import the Qt app or the training code.
"""

from viewers.skeleton_scene import SkeletonScene

__all__ = ["SkeletonScene"]
