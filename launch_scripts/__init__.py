"""The launch and analysis scripts, importable from the repository root (``launch_scripts.experiments``)."""
