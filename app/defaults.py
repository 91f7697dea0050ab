"""Every default, in one place: the problem parameters (kept with the solvers, in
:mod:`ebd.solver.defaults`, which cannot import the application) and the application's
own. The command line, project files, the model and the editor read them here."""
from ebd.solver.defaults import (
                             BETA,
                             CELL,
                             DEFORM_METHOD,
                             ETA,
                             GAMMA,
                             LAMBDA_R,
                             LAMBDA_S,
                             MAX_AREA,
                             RESIZE_METHOD,
                             SALIENCY_SMOOTHING,
                             TEMPORAL_WEIGHT,
)

#: How far (px) an object's mesh reaches beyond its contour (a project's ``expansion``):
#: an edge anti-aliased over one pixel, followed by the contour, still has partly
#: transparent pixels up to 1.5 px outside it (tests/test_outline.py; 1 px leaves some).
EXPANSION = 2.0
#: Frame rate of an animation.
FPS = 24.0
#: Length of an animation, in frames.
FRAMES = 48
#: How an animation moves between keyframes.
INTERPOLATION = "linear"
#: How far (px) a new object's mesh grows beyond its contour, so that anti-aliased edge
#: pixels come along; a project file without the field has none (its picture as before).
EXPANSION = 2.0
#: The largest expansion a project or the editor accepts (px).
MAX_EXPANSION = 200.0
#: A video's shot ends where the Bhattacharyya distance of two consecutive frames' HSV
#: histograms exceeds this (0: the same colours, 1: none in common).
CUT_THRESHOLD = 0.5

#: The fills of the area a deformed object leaves (ebd.model.inpaint_patch), and the default.
FILLS = ("shiftmap", "telea", "fsr")
FILL = "telea"  # no seam, no pasted structure (docs/cli.md: the fill)

__all__ = ["BETA", "CELL", "CUT_THRESHOLD", "DEFORM_METHOD", "ETA", "EXPANSION", "FILL", "FILLS",
           "FPS", "FRAMES", "GAMMA", "INTERPOLATION", "LAMBDA_R", "LAMBDA_S", "MAX_AREA",
           "MAX_EXPANSION", "RESIZE_METHOD", "SALIENCY_SMOOTHING", "TEMPORAL_WEIGHT"]
