"""preint's version (``preint.__version__``), in a module of its own so that :mod:`preint.table`
reads it without importing the package, whose ``__init__`` imports the modules."""
__version__ = "0.1.0"
