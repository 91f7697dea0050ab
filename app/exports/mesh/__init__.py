"""Mesh exports for engines and animation editors: glTF 2.0 and Spine."""
