"""Pure geometry and planning: no I/O, no clock. Units are metres, radians and seconds."""
