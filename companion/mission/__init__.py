"""Missions: the MAVLink mission model, file formats, the sans-IO mission protocol, safe writes."""
