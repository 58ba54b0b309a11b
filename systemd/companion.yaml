# companion serve configuration (docs/serve.md). Every key is optional except connect; an
# unknown key or a bad value stops the daemon with exit status 2, naming this file and the key.
# Command-line flags (--connect, --sensor-range, --state-dir, ...) override these.

# The flight controller's link (pymavlink URL): a serial port and baud rate (the Pi's UART,
# wired to the autopilot's TELEM2 = SERIAL2 with SERIAL2_PROTOCOL=2), or udpin:/udpout:/tcp:.
connect: /dev/ttyAMA0,921600

# Our MAVLink ids: the vehicle's own system id and MAV_COMP_ID_ONBOARD_COMPUTER (191).
system_id: 1
component_id: 191

# A file holding the MAVLink 2 signing passphrase (the key is its SHA-256, as MAVProxy
# derives it); null: unsigned.
signing_key_file: null

# Records (uploaded/original/pending missions), backups and status.json. Under systemd
# StateDirectory=companion makes /var/lib/companion.
state_dir: /var/lib/companion

# The planner: dγ target (m, how far the path may pass from a waypoint: Hota & Ghose 2017),
# chord tolerance of the densified arcs (m), the vehicle's mission capacity (items).
sensor_range_m: 40
chord_m: 2
capacity: 655

# When to smooth a ground station's new mission: on-upload (at once; armed in AUTO it waits
# until the vehicle leaves AUTO), disarmed-only, or off (watch and report only).
policy: on-upload

# The traffic replanner (docs/replanner.md): while armed in AUTO, ADS-B traffic predicted to
# enter the protected volume rewrites the mission ahead of the current item (verified), and
# the original comes back once the traffic is clear. off until proven in flight.
replanner: off
# Own ship's ICAO address (ADSB_ICAO_ID), e.g. 0xABCDEF: its own ADS-B out heard back is not
# traffic (null: none known). When nothing ahead resolves a conflict the replanner commands
# LOITER where own ship is (AUTO again once the traffic is past) or RTL.
own_icao: null
replanner_fallback: loiter

# A takeoff at home is planned to climb out along the heading the vehicle reports on the
# ground. While it is disarmed on the ground and holds our upload, the daemon re-plans that
# upload (from the original it replaced, verified) once the vehicle has turned more than
# heading_replan_deg (degrees; off: never) from the heading it was planned for and held the
# new heading (within 5°) for heading_hold_s seconds of the vehicle's clock. 10°: flown by
# the models, a launch 10° off flies the demo mission's corners up to 3.0 m off plan (2.1 m
# re-planned), 90° off up to 14 m; 5° off, re-planning gains nothing (benchmarks/
# heading_threshold.py).
heading_replan_deg: 10
heading_hold_s: 5

# Obstacle-field files (buildings and fences, as `companion plan --obstacles` reads) the
# transitions avoid; paths relative to this file.
obstacle_fields: []

# debug, info, warning or error (journald adds the timestamps).
log_level: info

# Download the mission and compare it with the records this often while disarmed (s): a
# same-length re-upload changes nothing the companion's link can see.
check_interval_s: 10

# After MISSION_CURRENT.total changes (a ground station's upload in progress), wait this long
# without further change before downloading (s). A download while the vehicle is still
# receiving that upload is denied by it and asked again every 0.1 s, so this only gathers
# the changes of one upload into one check.
settle_s: 0.2

# No vehicle heartbeat for this long (s): the link is lost, reconnect (with backoff).
link_timeout_s: 5

# Runs of a transfer that timed out or was refused before giving up.
attempts: 5

# At most one STATUSTEXT to the ground station per this many seconds.
statustext_interval_s: 1

# A check (download, plan, upload, verify) running longer than this (s) is taken as hung:
# the watchdog pings stop and systemd restarts the service.
check_timeout_s: 600
