"""preint: exact pre-integrated lookup tables for the emission-absorption model."""
__version__ = "0.1.0"
