"""planner: global paths on a map (map_server YAML or a scenario), replanning for PRM over
``planner/replan``. ``core`` is pure; ``service`` is the Zenoh shell."""
