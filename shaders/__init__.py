"""GLSL sources of the renderer (package data, read by ebd.resources)."""
