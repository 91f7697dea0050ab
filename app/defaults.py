"""The defaults the model, projects, the command line and the editor use: the problem
parameters (kept with the solvers, :mod:`solver.defaults`) and the application's own."""
from solver.defaults import (BETA, CELL, DEFORM_METHOD, ETA, GAMMA, LAMBDA_R, LAMBDA_S,
                             MAX_AREA, RESIZE_METHOD)

__all__ = ["BETA", "CELL", "DEFORM_METHOD", "ETA", "GAMMA", "LAMBDA_R", "LAMBDA_S",
           "MAX_AREA", "RESIZE_METHOD"]
