"""Shared runtime of all zenav services: session from flags/env, config, typed pub/sub, shutdown.

The zenoh-free parts (``config``, ``sync``) are what cores import; the Zenoh parts (``node``,
``zconfig``) load only when a shell asks for one of their names, so ``import services.x.core`` never
loads zenoh (tests/test_layering.py checks it).
"""

from importlib import import_module

_EXPORTS = {
    "ConfigError": "config", "NavConfig": "config", "load_config": "config",
    "StampBuffer": "sync", "StampGate": "sync", "StampMatcher": "sync", "interpolate_odom": "sync",
    "interpolate_pose": "sync",
    "Node": "node", "QueryError": "node", "StopFlag": "node", "TypedPublisher": "node",
    "add_common_args": "node", "run_service": "node", "service_parser": "node", "setup_logging": "node",
    "DEFAULT_ENDPOINT": "zconfig", "ZenohOptions": "zconfig", "add_zenoh_args": "zconfig",
    "router_options": "zconfig", "zenoh_options": "zconfig",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'services.runtime' has no attribute {name!r}")
    value = getattr(import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value
