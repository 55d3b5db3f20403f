"""One router per resource: ``plans`` and ``track``."""
