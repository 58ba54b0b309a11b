"""Geometry: vectors, pieces (lines, arcs, paths), exact tests, the spatial index, track
comparison. No I/O, no clock. Units are metres, radians and seconds."""
