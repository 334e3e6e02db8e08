"""fishaware: the shared vocabulary of the fish-aware ROV controller.

Frames, poses, the dataclasses that cross package lines, mission paths, config loading and the
command-line entry point. Everything here depends on numpy (and PyYAML for config) only.
"""

__version__ = "0.1.0"
