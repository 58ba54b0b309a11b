# The link is down from 20 s to 40 s (simulated); two ADS-B intruders on straight tracks.
seed: 5
outages:
  - {start_s: 20, end_s: 40}
traffic:
  - {icao: 0xC0FFEE, callsign: INTR1, start: [800, -300, 120], velocity: [-15, 10, 0]}
  - {icao: 0x00BEEF, callsign: INTR2, start: [-500, 500, 200], velocity: [0, -20, -1],
     from_s: 5, to_s: 600}
