"""local_map service: the paper's egocentric local grid map (Tables 1-2) from ``scan`` and ``odom``."""

from .core import LocalMapCore

__all__ = ["LocalMapCore"]
