"""UAV facade window detection and counting toolkit (importable package)."""
from src.config import register_resolvers as _register_resolvers

_register_resolvers()
