"""Every default of a problem, in one place: the command line, project files, the
editor and the solvers' callers read them from here."""

#: Saliency rank below which a triangle belongs to the similarity set (deformation).
LAMBDA_S = 0.33
#: Saliency rank from which a triangle belongs to the rigid set (deformation).
LAMBDA_R = 0.75
#: Weight of the rigidity term (deformation).
ETA = 1.0
#: Largest triangle area, px^2, of a contour's mesh.
MAX_AREA = 60.0
#: Side, px, of a resizing grid's quads.
CELL = 16.0
#: Allowed extra stretch of flat regions (resizing).
GAMMA = 2.0
#: How fast detail makes grid cells isotropic (resizing).
BETA = 20.0
#: Frame rate of an animation.
FPS = 24.0
#: Length of an animation, in frames.
FRAMES = 48
#: How an animation moves between keyframes.
INTERPOLATION = "linear"
#: The deformation and resizing method.
METHOD = "ebd"
