"""The thin asyncio MAVLink transport over pymavlink that drives the sans-IO mission protocol
(MAVLink 2: ``companion/__init__.py`` sets ``MAVLINK20`` before pymavlink is imported)."""
