"""The model: deformation and resize problems as frozen values, and prepare()."""
