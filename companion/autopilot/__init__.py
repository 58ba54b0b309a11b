"""All we know of ArduPlane and PX4: parameters and firmware defaults, storage rules, the L1
guidance and flight models, and the planning settings derived from them."""
