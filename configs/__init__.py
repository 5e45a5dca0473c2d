"""Configuration: YAML files (the defaults live in them) and the pydantic models that validate them.

Every loader raises :class:`ConfigError` naming the file, the key and what is allowed.
"""

from configs.loader import CONFIG_DIR, ConfigError, load_model, load_yaml

__all__ = ["CONFIG_DIR", "ConfigError", "load_model", "load_yaml"]
