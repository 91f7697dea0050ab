"""Scripts, run from the repository root as ``python -m scripts.NAME``."""
