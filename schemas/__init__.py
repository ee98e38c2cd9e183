"""zenav message contracts: keys, pydantic models, msgpack codec. See DESIGN section 4."""

from .arrays import Array
from .keys import DEFAULT_ROBOT, Keys, robot_namespace
from .messages import *  # noqa: F401,F403  (the public contract is the module's models)
from .messages import ALL_MESSAGES, MESSAGE_FOR_KEY, SCHEMA_VERSION, Message, MessageError
