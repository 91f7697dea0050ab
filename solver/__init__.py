"""Energy-based image deformation solvers (Karni, Freedman, Gotsman 2009).

Pure numpy/scipy: this package never imports Qt or OpenGL.
"""
