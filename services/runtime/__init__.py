"""Shared runtime of all zenav services: session from flags/env, config, typed pub/sub, shutdown."""

from .config import ConfigError, NavConfig, load_config
from .node import Node, QueryError, StopFlag, TypedPublisher, add_common_args, run_service, service_parser, setup_logging
from .sync import StampBuffer, StampMatcher, interpolate_pose
from .zconfig import DEFAULT_ENDPOINT, ZenohOptions, add_zenoh_args, router_options, zenoh_options

__all__ = [
    "ConfigError", "NavConfig", "load_config", "Node", "QueryError", "StopFlag", "TypedPublisher", "add_common_args",
    "run_service", "service_parser", "setup_logging", "StampBuffer", "StampMatcher", "interpolate_pose", "DEFAULT_ENDPOINT", "ZenohOptions",
    "add_zenoh_args", "router_options", "zenoh_options",
]
