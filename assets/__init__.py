"""The MJCF scene template, shipped in the package as ``mjfrontal.assets`` (see pyproject.toml)."""
