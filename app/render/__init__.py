"""Drawing a textured mesh: OpenGL, the CPU fallback, premultiplied alpha."""
