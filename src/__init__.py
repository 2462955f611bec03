"""UAV facade window detection and counting toolkit (importable package)."""
from windowcount.config import register_resolvers as _register_resolvers

_register_resolvers()
