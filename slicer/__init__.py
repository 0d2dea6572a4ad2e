"""slicer: OpenGL texture-slicing volume renderer with pre-integrated compositing."""
__version__ = "0.1.0"
