# The vehicle power-cycles while the second upload (the first is the ground station's) has
# stored 6 items: the transfer is forgotten, the stored mission is part new, part old, and for
# the first 2 s after boot every upload gets NO_SPACE.
seed: 1
reboots:
  - {after_upload_items: 6, upload: 2, down_s: 3}
