"""Exports: frames (GIF, MP4, PNG), OpenRaster, and meshes."""
