"""voxmodal.render — pictures, movies, playback, and the command line on top of fem and modal.

pyvista is imported lazily inside the functions that draw, so ``voxmodal mesh`` and
``voxmodal modes`` never need a display.
"""

__version__ = "0.1.0"
