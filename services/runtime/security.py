"""Who may say what on the network: one Zenoh identity per service, ACL rules per key, credentials.

On by default (``ZENAV_AUTH=off`` turns it off, for a router you do not control). The router checks a
user/password per connection (``transport/auth/usrpwd``) and an access-control list (``access_control``,
default deny): every identity may subscribe and query anything (reads), but puts only the keys in its row
of ``GRANTS`` and declares only its own queryables. So only behavior puts ``cmd_vel``, only motor_bridge
``base/cmd``, only the laser source (sensor_sim, hokuyo) ``scan``, only the operator releases the e-stop.
A new service is one row. Facts checked against eclipse-zenoh 1.10.2: docs/security.md.

Credentials: random passwords, generated on first use into ``credentials.json`` in the state directory
(``services.runtime.state_store.state_dir``, mode 0600; never committed); the router's dictionary file is
written from it. Rotation: ``zenav credentials --rotate`` (docs/security.md). No zenoh import here.
"""

from __future__ import annotations

import json
import os
import secrets
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from schemas import keys as k

from .state_store import state_dir

CREDENTIALS_FILE = "credentials.json"
DICTIONARY_FILE = "router-users.txt"


@dataclass(frozen=True)
class Grant:
    """What one identity may do beyond reading: keys it puts and queryables it serves (robot suffixes)."""

    put: tuple[str, ...] = ()
    serve: tuple[str, ...] = ()
    everything: bool = False      # the test harness's own probe only (never in a deployed router)


_ENGAGE = (k.ESTOP,)              # every service may engage the e-stop; only the operator may release it

#: One row per identity. The identity of a service is its name (``Node(name)``).
GRANTS: dict[str, Grant] = {
    "sensor_sim": Grant(put=(k.SCAN, k.BASE_STATE, k.POSE, k.SIM_TRUTH, k.SIM_CLOCK, k.SIM_WORLD, *_ENGAGE),
                        serve=(k.SIM_WORLD,)),
    "hokuyo": Grant(put=(k.SCAN, *_ENGAGE)),
    "motor_bridge": Grant(put=(k.BASE_CMD, k.ODOM, k.MOTOR_BRIDGE_STATUS, *_ENGAGE)),
    "local_map": Grant(put=(k.LOCAL_MAP, *_ENGAGE)),
    "planner": Grant(put=(k.PLAN, *_ENGAGE), serve=(k.PLANNER_REPLAN,)),
    "behavior": Grant(put=(k.CMD_VEL, k.BEHAVIOR_STATE, k.NAV_STATUS, *_ENGAGE)),
    "localizer": Grant(put=(k.POSE, k.MAP_ODOM, k.LOCALIZER_STATUS, *_ENGAGE)),
    # ROS -> zenav: RViz's goal and pose estimate; a ROS laser driver's scan and a ROS base's odom when
    # those streams are switched on (ros2_bridge.subscribe.scan / odom; docs/ros2.md). Never cmd_vel.
    "ros2_bridge": Grant(put=(k.GOAL, k.INITIAL_POSE, k.SCAN, k.ODOM, *_ENGAGE)),
    # People and their tools (zenav goal/echo/topics, the launcher's own client session, compose's goal).
    "operator": Grant(put=(k.GOAL, k.INITIAL_POSE, k.SIM_CONTROL, k.ESTOP, k.ESTOP_RELEASE)),
    # zenav play --live: a recording's laser and odometry (and goal) stand in for the drivers.
    "player": Grant(put=(k.SCAN, k.ODOM, k.GOAL)),
    # Read-only: health checks, the read-only REST bridge, zenav echo/topics.
    "observer": Grant(),
    # The hardware emulator rig (zenav/emulators/rig.py --publish): ground truth beside real drivers.
    "rig": Grant(put=(k.POSE, k.SIM_TRUTH)),
}

READ_INGRESS = ["declare_subscriber", "query", "liveliness_query", "declare_liveliness_subscriber"]
READ_EGRESS = ["put", "delete", "reply", "liveliness_token", "declare_subscriber", "declare_queryable",
               "declare_liveliness_subscriber"]
ALL_MESSAGES = ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                "liveliness_token", "liveliness_query", "declare_liveliness_subscriber"]


def auth_enabled() -> bool:
    return os.environ.get("ZENAV_AUTH", "on").strip().lower() not in ("0", "off", "false", "no")


def _any_robot(suffix: str) -> str:
    # Every robot namespace (robot/r1, site/a/robot/7): the rules hold whatever --robot says.
    return f"**/{suffix}"


def acl_config(grants: dict[str, Grant] | None = None) -> dict:
    """The router's ``access_control`` block for ``grants`` (default ``GRANTS``)."""
    grants = GRANTS if grants is None else grants
    rules = [
        {"id": "read-in", "permission": "allow", "flows": ["ingress"], "messages": READ_INGRESS, "key_exprs": ["**"]},
        {"id": "read-out", "permission": "allow", "flows": ["egress"], "messages": READ_EGRESS, "key_exprs": ["**"]},
        {"id": "alive", "permission": "allow", "flows": ["ingress"], "messages": ["liveliness_token"],
         "key_exprs": [_any_robot(f"{k.ALIVE}/**")]},
    ]
    subjects, policies = [], []
    for name, g in grants.items():
        mine = ["read-in", "read-out", "alive"]
        if g.everything:
            rules.append({"id": f"{name}-all", "permission": "allow", "flows": ["ingress", "egress"],
                          "messages": ALL_MESSAGES, "key_exprs": ["**"]})
            mine.append(f"{name}-all")
        if g.put:
            rules.append({"id": f"{name}-put", "permission": "allow", "flows": ["ingress"], "messages": ["put"],
                          "key_exprs": [_any_robot(s) for s in g.put]})
            mine.append(f"{name}-put")
        if g.serve:
            rules.append({"id": f"{name}-serve", "permission": "allow", "flows": ["ingress"],
                          "messages": ["declare_queryable", "reply"], "key_exprs": [_any_robot(s) for s in g.serve]})
            rules.append({"id": f"{name}-serve-q", "permission": "allow", "flows": ["egress"],
                          "messages": ["query"], "key_exprs": [_any_robot(s) for s in g.serve]})
            mine += [f"{name}-serve", f"{name}-serve-q"]
        subjects.append({"id": name, "usernames": [name]})
        policies.append({"rules": mine, "subjects": [name]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


# -- credentials ------------------------------------------------------------------------------------------
@dataclass
class Credentials:
    """Passwords per identity, kept in ``<dir>/credentials.json``."""

    directory: Path
    users: dict[str, str] = field(default_factory=dict)

    @property
    def path(self) -> Path:
        return self.directory / CREDENTIALS_FILE

    def password(self, identity: str) -> str:
        if identity not in self.users:
            raise KeyError(f"no credentials for identity {identity!r} in {self.path} "
                           f"(known: {', '.join(sorted(self.users))})")
        return self.users[identity]

    def write_dictionary(self, path: Path | None = None) -> Path:
        """The router's ``user:password`` file (mode 0600)."""
        path = path or self.directory / DICTIONARY_FILE
        _write_private(path, "".join(f"{u}:{p}\n" for u, p in sorted(self.users.items())))
        return path


def _write_private(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        os.fchmod(fd, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def credentials_dir() -> Path:
    """Where this process finds the credentials: ``ZENAV_CREDENTIALS_DIR``, else the state directory. A
    launcher that gives its services their own state directory (one per bench run) passes this on, so the
    router it hosts and the services it starts read the same passwords."""
    return Path(os.environ.get("ZENAV_CREDENTIALS_DIR") or state_dir())


def load_credentials(directory: Path | None = None, identities: tuple[str, ...] = (), *,
                     rotate: bool = False) -> Credentials:
    """The credentials in ``directory`` (the state directory by default), created on first use, with a
    password for every identity of ``GRANTS`` and ``identities``. ``rotate`` draws new passwords for all."""
    directory = Path(directory) if directory is not None else credentials_dir()
    directory.mkdir(parents=True, exist_ok=True, mode=0o700)
    path = directory / CREDENTIALS_FILE
    users: dict[str, str] = {}
    if path.exists() and not rotate:
        try:
            users = dict(json.loads(path.read_text())["users"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise RuntimeError(f"{path}: unreadable credentials ({exc}); remove it to generate new ones") from None
    wanted = tuple(GRANTS) + tuple(identities)
    missing = [i for i in wanted if i not in users]
    if missing or rotate:
        for i in missing:
            users[i] = secrets.token_urlsafe(24)
        if not path.exists() or rotate:
            _write_private(path, json.dumps({"users": users}, indent=1))
        else:
            # Several processes may start at once: keep whatever is on disk, add only what it lacks.
            on_disk = dict(json.loads(path.read_text())["users"])
            users = {**users, **on_disk}
            _write_private(path, json.dumps({"users": users}, indent=1))
    return Credentials(directory, users)


#: identities granted by a router of their own, beyond GRANTS (a test harness's; see ``register_identity``)
_REGISTERED: set[str] = set()


def register_identity(identity: str) -> None:
    """Say that ``identity`` is granted by a router configured for it (a harness's router with extra
    grants), so a client speaking as it is not warned that a zenav router will refuse it."""
    _REGISTERED.add(identity)


def client_auth(identity: str, directory: Path | None = None) -> dict:
    """The ``transport/auth/usrpwd`` block a client of identity ``identity`` sends."""
    if identity not in GRANTS and identity not in _REGISTERED:
        import logging

        logging.getLogger("zenav.security").warning(
            "identity %r has no row in GRANTS (services/runtime/security.py): a zenav router will refuse it; "
            "add a row for a new service (or pass --identity)", identity)
    creds = load_credentials(directory, (identity,) if identity not in GRANTS else ())
    return {"user": identity, "password": creds.password(identity)}


def router_security(directory: Path | None = None, grants: dict[str, Grant] | None = None) -> dict[str, dict]:
    """The router's ``transport/auth/usrpwd`` and ``access_control`` blocks (the dictionary file is written)."""
    grants = GRANTS if grants is None else grants
    creds = load_credentials(directory, tuple(g for g in grants if g not in GRANTS))
    chosen = Credentials(creds.directory, {u: p for u, p in creds.users.items() if u in grants})
    extra = sorted(set(grants) - set(GRANTS))
    dictionary = chosen.write_dictionary(creds.directory / (DICTIONARY_FILE if not extra else
                                                            f"router-users-{'-'.join(extra)}.txt"))
    return {"transport/auth/usrpwd": {"dictionary_file": str(dictionary)}, "access_control": acl_config(grants)}


def tls_config(router: bool) -> dict | None:
    """``transport/link/tls`` from ``ZENAV_TLS_DIR`` (ca.pem, and cert.pem + key.pem for this side), mutual
    when ``ZENAV_MTLS=1``; None without it. Endpoints must then be ``tls/host:port`` (docs/security.md)."""
    d = os.environ.get("ZENAV_TLS_DIR")
    if not d:
        return None
    d = Path(d)
    mtls = os.environ.get("ZENAV_MTLS", "0").strip().lower() in ("1", "true", "yes", "on")
    cfg: dict = {"root_ca_certificate": str(d / "ca.pem"), "enable_mtls": mtls}
    if router:
        cfg |= {"listen_private_key": str(d / "key.pem"), "listen_certificate": str(d / "cert.pem")}
    elif mtls:
        cfg |= {"connect_private_key": str(d / "key.pem"), "connect_certificate": str(d / "cert.pem")}
    return cfg
